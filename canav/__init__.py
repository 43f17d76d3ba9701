"""canav: MEMS IMU / RTK GNSS navigation and guidance on the CAN bus.

Data flows one way: CAN frames -> typed sensor samples (canav.samples) ->
navigator (canav.nav) -> navigation solution -> guidance (canav.guidance) ->
CAN frames (canav.bus). Conventions: docs/conventions.md.
"""

__version__ = "0.1.0"
