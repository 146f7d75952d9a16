"""Cross-stage code: the pipeline engine, artifact IO, typed configs and the G1 description."""
