"""The reports (granval.reports), the top floor: the Appendix A report, the curtain report and the verification
section as self-contained HTML and PDF, and the make pipeline's steps after the runs (`pipeline`)."""
