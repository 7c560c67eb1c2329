"""The wire: drive protocols over python-can, between the controller's run loop and the plant FMU.

Generic modules, one job each (none knows a drive protocol or the joint count):
    protocols      the registry: the drive file's `protocol = "NAME"` -> its plug-in (DriveProtocol)
    drive_config   the drive file's generic part (protocol, bus bitrate and load, joints' names)
    bus            a python-can bus from "INTERFACE:CHANNEL" (virtual, socketcan, udp_multicast, ...)
    lockstep       a synchronous bus: frames handled in the sender's thread (in-process lockstep)
    wire           counting what arrives unexpected
    busload        frame bits (classic and CAN FD), the load of a cycle, its refusal
    timing         the period on the wire, real-time statistics
    canlog         candump logs of a run
    dbc            `python -m bridge.dbc`: the DBC of a setup, from its protocol
    inprocess      master and virtual drives in one process

Protocols, a package each: cia402 (CiA 402 cyclic synchronous torque over CANopen), mit (MIT mode).
"""
