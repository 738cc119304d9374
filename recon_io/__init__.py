"""Reading input arrays and writing job outputs; shared by the CLI, the workers and the service."""

from recon_io.readers import read_array, read_inputs
from recon_io.writers import OUTPUT_FILES, write_outputs

__all__ = ["OUTPUT_FILES", "read_array", "read_inputs", "write_outputs"]
