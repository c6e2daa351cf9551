"""The ground station's error kinds and exit codes, shared by the CLI and its commands.

Exit codes: 0 success, 2 bad input (the message names what is wrong; nothing is sent or
written), 1 a run or a vehicle that failed (groundstation.client.vehicle.ClientError)."""

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A command-line value is unusable (exit 2, nothing done)."""
