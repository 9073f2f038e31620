"""Running the rig: a run here, in a network namespace or in the test guest (`run`), the guest
and its settings (`vm`), vcan and namespaces, the CAN interface check, real drives' tools."""
