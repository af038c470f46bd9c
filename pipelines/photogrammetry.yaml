# The photogrammetric model of a dive's objects, with the map and the report (minutes per dive on a CPU).
name: photogrammetry
stages:
  - type: ingest
  - type: map
  - type: reconstruct       # WS/<dive>/reconstruct/: model.glb, OBJ, PLY, COLMAP model, metrics.json
    options:
      object: null          # an object id keeps only the images that see it and crops the model to it
  - type: report            # the report shows the model's metrics
