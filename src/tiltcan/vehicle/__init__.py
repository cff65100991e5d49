"""The vehicle side of the wire: input roles read from a vehicle's own DBC.

:mod:`tiltcan.vehicle.inputmap` builds, from the settings, which frame each input role
(``pendulum``, ``gyro``, ``accel``, ``pot``, ``speed``, ``yaw``) comes from, and decodes
such a frame into the role's values in the spec's units and signs (:mod:`.decode`), with
the message's integrity check (:mod:`.integrity`). :mod:`.ids` moves tiltcan's own IDs and
refuses collisions. Nothing here knows about pendulums.
"""
