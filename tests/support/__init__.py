"""Helpers shared by the tests (``tests/`` is on ``sys.path`` under pytest).

* :mod:`.fleet`: a fleet of link emulators on a simulated bus with a tiny host, in virtual time;
* :mod:`.host_driver`: drive a sans-IO host core by hand (frames in, timers fired).

Firmware-side helpers live with the firmware (``link_firmware.testing``), a run's outcome with
the simulation (``chainfold.sim.outcome``).
"""
