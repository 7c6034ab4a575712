"""The pattern-screen twin: firmware emulator (:mod:`.firmware`) behind a pty and a TCP socket
(:mod:`.host`), run standalone by ``cell twin screen`` (:mod:`.standalone`)."""

from sim.screen.firmware import ScreenFirmware, ScreenSession

__all__ = ["ScreenFirmware", "ScreenSession"]
