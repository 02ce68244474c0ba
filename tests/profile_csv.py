"""A profile CSV (comparison.profiles.write_profile) read back with the dtypes it was written with."""
import numpy as np
import pandas as pd


def read_profile(path) -> pd.DataFrame:
    """Counts (ix, iy, n) as integers, the rest as floats."""
    table = pd.read_csv(path)
    counts = {"ix", "iy", "n"}
    return table.astype({c: (np.int64 if c in counts else float) for c in table.columns})
