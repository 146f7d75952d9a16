"""The robot-PC runtime of a deploy bundle: torch-free, simulator-free (``pip install '.[robot]'``).

Imports numpy, onnxruntime, pyyaml and cyclonedds only; ``python -m stages.deploy.runtime --help``.
"""
