"""The controller interface's version: what a controller in the loop may rely on.

docs/controller_interface.md is the contract (topics, types, fields, QoS, stamps, start-up,
re-sends, the realtime budget, what each wrong answer gets, the end of the run). Its version is
an integer, raised whenever a controller written against the previous version could fail
against the new one (a topic, a field, a rule). The plant declares the version it speaks as the
read-only parameter ``controller_interface_version``; the bring-up writes it into the run record
and the recorder into the bag (``delta_bag.run_record``).
"""

CONTROLLER_INTERFACE_VERSION = 1
"""The version of docs/controller_interface.md this build of the plant speaks."""

CONTROLLER_INTERFACE_PARAMETER = "controller_interface_version"
"""Name of the plant's read-only parameter holding :data:`CONTROLLER_INTERFACE_VERSION`."""
