"""The report: one self-contained HTML file (figures embedded, works offline) and report.json beside it."""
