"""kneesea.rig (see docs/architecture.md): the simulated orthosis behind the real driver.

* :mod:`kneesea.rig.session` — the simulated orthosis and person (:mod:`kneesea.sim`) driven by
  the simulated EPOS on python-can's virtual bus, and the unchanged
  :class:`~kneesea.hardware.EposDrive` talking to it, in this process; the driver's settings for
  the runtime (:func:`~kneesea.rig.session.drive_config`).
* :mod:`kneesea.rig.process` — the same with the plant and the node in a process of their own
  (UDP-multicast CAN), for real-time runs.

Nothing is imported here, so that ``kneesea.rig.process`` (multiprocessing, canopen) loads only
when a session asks for it.
"""
