"""The wire: CiA 402 over python-can, between the controller's run loop and the plant FMU.

One module per layer, one job each:
    bus            a python-can bus from "INTERFACE:CHANNEL" (virtual, socketcan, udp_multicast, ...)
    drive_config   the drive configuration file (node ids, scaling, torques, bitrate, timeouts)
    codec          SI units <-> wire integers: the only place scaling and quantization happen
    cia402         the drive profile: objects, PDO layout, controlword/statusword, state machine
    pdo            the per-frame struct layout compiled from canopen's PDO maps
    wire           counting what arrives unexpected
    busload        frame bits, the load of a cycle, its refusal
    timing         the period on the wire, real-time statistics
    drive          plant side: the virtual drives around one plant FMU
    master         controller side: the HardwareInterface over the bus
    canlog, dbc    candump logs of a run, the DBC that decodes them
    inprocess      master and virtual drives in one process (`virtual`)
"""
