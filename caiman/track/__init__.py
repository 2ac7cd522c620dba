"""MLflow tracking: the store, run lifecycle, the model registry and queries into pandas."""
