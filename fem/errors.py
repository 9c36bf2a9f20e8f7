"""The one exception type voxmodal raises for bad input."""


class VoxmodalError(ValueError):
    """Bad input or a result that cannot be trusted; the message names the problem."""
