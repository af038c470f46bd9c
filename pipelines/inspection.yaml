# The inspection chain on a dive: maps, the navigation audit by stereo referencing, coverage, the next dive's photo
# passes, the report (pipelines/photogrammetry.yaml adds the 3D model, which takes minutes).
name: inspection
stages:
  - type: ingest
  - type: map
    options:
      resolution: 0.1
  - type: reference         # WS/<dive>/reference/audit.json: the navigation against stereo referencing to the CPs
  - type: coverage          # WS/<dive>/plan/coverage/coverage.json: what the cameras and the sonar saw
  - type: plan_photo        # WS/<dive>/plan/photo_<object>/: photo passes for the next dive, checked
  - type: report            # WS/<dive>/report/report.html, self-contained
