"""Settings of the output profiles (TOML tables ``[profiles]``, ``[profiles.j1939]``, ``[profiles.canopen]``)."""

from dataclasses import field

from tiltcan.schema import setting, settings_dataclass

AXES = ("roll", "pitch")
ON_LOST = ("next", "silent")


@settings_dataclass
class J1939Settings:
    enabled: bool = setting(False, doc="send SSI2 (PGN 61481) and DM1 as a J1939 node, with address claiming")
    preferred_address: int = setting(226, min=0, max=253, doc="the source address claimed first (J1939-81)")
    on_lost: str = setting(
        "next", choices=ON_LOST,
        doc="when a node with a higher-priority NAME takes the address: 'next' claims the next free address in "
            "[address_min, address_max] (needs arbitrary_address_capable), 'silent' sends Cannot Claim and stops",
    )
    address_min: int = setting(128, min=0, max=253, doc="lowest address tried after losing the preferred one")
    address_max: int = setting(247, min=0, max=253, doc="highest address tried after losing the preferred one")
    arbitrary_address_capable: bool = setting(True, doc="NAME bit 63: this node may take another address")
    industry_group: int = setting(0, min=0, max=7, doc="NAME industry group (0 global, 2 agricultural, 4 construction...)")
    vehicle_system_instance: int = setting(0, min=0, max=15, doc="NAME vehicle system instance")
    vehicle_system: int = setting(0, min=0, max=127, doc="NAME vehicle system")
    function: int = setting(0, min=0, max=255, doc="NAME function")
    function_instance: int = setting(0, min=0, max=31, doc="NAME function instance")
    ecu_instance: int = setting(0, min=0, max=7, doc="NAME ECU instance")
    manufacturer_code: int = setting(0, min=0, max=2047, doc="NAME manufacturer code (SAE-assigned)")
    identity_number: int = setting(0, min=0, max=2097151, doc="NAME identity number (unique per unit, e.g. its serial)")
    ssi2_cycle_ms: int = setting(10, unit="ms", min=10, max=1000, doc="SSI2 (PGN 61481) cycle, priority 3")
    ari: bool = setting(False, doc="also send ARI (PGN 61482, angular rate): TiltRate as the configured axis' rate")
    dm1_cycle_ms: int = setting(1000, unit="ms", min=100, max=10000, doc="DM1 (active faults) cycle")


@settings_dataclass
class CANopenSettings:
    enabled: bool = setting(False, doc="be a CiA 410 inclinometer (NMT, SDO server, TPDO1, heartbeat, EMCY)")
    node_id: int = setting(10, min=1, max=127, doc="CANopen node-ID")
    heartbeat_ms: int = setting(1000, unit="ms", min=0, max=65535, doc="0x1017 producer heartbeat time at boot (0 = off)")
    event_timer_ms: int = setting(10, unit="ms", min=0, max=65535, doc="0x1800:05 TPDO1 event timer at boot (0 = off)")
    resolution: int = setting(10, min=1, max=1000, doc="0x6000 at boot: slope unit in 0.001 deg (10 = 0.01 deg)")
    store_file: str = setting(
        "", doc="where 0x1010 stores parameters (the mounting zero as a params file); '' = beside run's --state "
                "file as CHANNEL.canopen.toml, or storing is refused (abort 0x08000020) without --state",
    )


@settings_dataclass
class ProfilesSettings:
    tiltcan: bool = setting(True, doc="send tiltcan's own frames (dbc/tiltcan.dbc)")
    axis: str = setting("roll", choices=AXES, doc="which inclinometer axis TiltAngle is (the mounting decides)")
    j1939: J1939Settings = field(default_factory=J1939Settings)
    canopen: CANopenSettings = field(default_factory=CANopenSettings)
