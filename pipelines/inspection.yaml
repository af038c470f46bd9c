# The full inspection chain. It holds the stages auvpost has so far and grows with them
# (reference, reconstruct, plan and report join as they are built).
name: inspection
stages:
  - type: ingest
  - type: map
    options:
      resolution: 0.1
  - type: report            # WS/<dive>/report/report.html, self-contained
