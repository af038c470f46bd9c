# Map and plan only: the sonar survey of a dive. (`plan` joins when it exists.)
name: survey
stages:
  - type: ingest            # read the whole log once, check it, keep its summary
  - type: map
    options:
      resolution: 0.1       # m
