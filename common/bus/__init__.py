"""The bus: the only modules of stereonav that import zenoh.

- :mod:`.config`: the shared flags (``--mode --connect --listen --config``) and the tuned
  ``zenoh.Config`` they make; :mod:`.session`: opening a session signals can interrupt;
- :mod:`.status`: liveliness tokens and status queryables; :mod:`.shell`: the Zenoh shell
  of a pipeline service; :mod:`.shm`: shared memory;
- :mod:`.entities`: generic publisher (with attachments), subscriber and liveliness token
  for the areas above the bus (ROS 2).
"""
