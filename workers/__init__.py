"""RQ job functions and the worker entry point. JAX is imported only inside a job's execution."""
