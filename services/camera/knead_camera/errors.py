"""The service's exits: every refusal is one line on stderr starting `knead-camera:` and a
distinct exit code, so a launcher (and the test driver) can tell a bad input from a camera
that went away without parsing prose."""

#: Exit code of a clean stop (SIGINT/SIGTERM, `--frames N` reached, the end of a playback).
EXIT_OK = 0
#: Exit code of an unusable input: a bad argument, scene or extrinsics file, no such camera.
EXIT_INPUT = 2
#: Exit code of a camera that stopped delivering frames (unplugged, a USB reset).
EXIT_VANISHED = 3


class CameraError(Exception):
    """A refusal: `message` is printed after `knead-camera: `, `code` is the exit code."""

    def __init__(self, message: str, code: int = EXIT_INPUT):
        super().__init__(message)
        self.message = message
        self.code = code


class DeviceVanished(CameraError):
    """No frame within `--timeout`: the device is gone; nothing further is published."""

    def __init__(self, message: str):
        super().__init__(message, EXIT_VANISHED)
