"""The HTTP API. Never imports JAX: the API process stays light and starts fast."""
