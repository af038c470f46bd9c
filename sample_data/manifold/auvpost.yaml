ingest:
  origin:
  - 5.73
  - 58.97
