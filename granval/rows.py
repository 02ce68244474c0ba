"""The room of the neighbour list's rows, one number both floors read: the Numba engine scans the list into rows
with it (solver/neighbours.py) and the memory estimate counts it (granval/limits.py)."""

# free entries a row of the scan gets beyond the longest row of the list before; a row that outgrows them is
# scanned again with more room, so the number changes no result, only the memory and the rescans
ROW_ROOM = 16
