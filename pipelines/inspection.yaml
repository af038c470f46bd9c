# The full inspection chain of the steps auvpost has so far; reference and reconstruct join as they are built.
name: inspection
stages:
  - type: ingest
  - type: map
    options:
      resolution: 0.1
  - type: coverage          # WS/<dive>/plan/coverage/coverage.json: what the cameras and the sonar saw
  - type: plan_photo        # WS/<dive>/plan/photo_<object>/: photo passes for the next dive, checked
  - type: report            # WS/<dive>/report/report.html, self-contained
