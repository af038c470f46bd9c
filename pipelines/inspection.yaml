# The inspection chain on a dive: maps, the navigation audit by stereo referencing, the textured 3D model of what
# the map found, coverage, the next dive's photo passes, the report (pipelines/photogrammetry.yaml makes the model
# of the whole dive instead).
name: inspection
stages:
  - type: ingest
  - type: map
    options:
      resolution: 0.1
  - type: reference         # WS/<dive>/reference/audit.json: the navigation against stereo referencing to the CPs
  - type: reconstruct       # WS/<dive>/reconstruct/model.glb: from the images that see the detected objects
    options:
      object: detected
      sift_max_features: 2048 # on the whole sample, F@2cm 0.807 as with 8192 (0.804), SfM 1.5 × faster
      spatial_neighbors: 10
  - type: model             # WS/<dive>/model/: the model from the MBES returns alone, checked against the photos'
    options:
      object: detected
  - type: coverage          # WS/<dive>/plan/coverage/coverage.json: what the cameras and the sonar saw
  - type: plan_photo        # WS/<dive>/plan/photo_<object>/: photo passes for the next dive, checked
  - type: report            # WS/<dive>/report/report.html, self-contained, with interactive 3D views
