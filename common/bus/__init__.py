"""The bus: the only modules of stereonav that import zenoh.

- :mod:`.config`: the shared flags (``--mode --connect --listen --config``) and the tuned
  ``zenoh.Config`` they make; :mod:`.session`: opening a session signals can interrupt;
- :mod:`.status`: liveliness tokens and status queryables; :mod:`.shell`: the Zenoh shell
  of a pipeline service; :mod:`.certs`: a private PKI and the TLS configs that use it
  (no zenoh needed to write them).
"""
