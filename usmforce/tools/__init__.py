"""Tools around the models: `usmforce build` (over usmforce.builder), check-controller, new-controller, init, the docs and README generators."""
