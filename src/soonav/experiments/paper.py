"""Published numbers from the SOON paper (CVPR 2021), for orientation beside ours.

They were measured on the FAO dataset with real images; soonav's numbers come from other
data (generated houses or fao-reverie) and object-semantic features, so compare trends only.
"""

from __future__ import annotations

#: Table 3: OSR, SR, SPL, SFPL per split (val seen instructions, val seen house, test unseen house).
TABLE3 = {
    "random": {
        "val_seen_instrs": (0.1, 0.0, 1.5, 1.4),
        "val_seen_house": (0.4, 0.1, 0.0, 0.9),
        "test": (2.7, 2.1, 0.4, 0.0),
    },
    "speaker_follower": {
        "val_seen_instrs": (97.8, 97.9, 97.7, 24.5),
        "val_seen_house": (69.4, 61.2, 60.4, 9.1),
        "test": (9.8, 7.0, 6.1, 0.6),
    },
    "rcm": {
        "val_seen_instrs": (89.1, 84.0, 82.6, 10.9),
        "val_seen_house": (72.7, 62.4, 60.9, 7.8),
        "test": (12.4, 7.4, 6.2, 0.7),
    },
    "auxrn": {
        "val_seen_instrs": (98.7, 98.4, 97.4, 13.7),
        "val_seen_house": (78.5, 68.8, 67.3, 8.3),
        "test": (11.0, 8.1, 6.7, 0.5),
    },
    "gbe_no_ge": {
        "val_seen_instrs": (91.8, 89.5, 88.3, 24.2),
        "val_seen_house": (73.0, 62.5, 60.8, 6.7),
        "test": (18.8, 11.4, 8.7, 0.8),
    },
    "gbe": {
        "val_seen_instrs": (98.6, 98.4, 97.9, 44.2),
        "val_seen_house": (64.1, 76.3, 62.5, 7.3),
        "test": (19.5, 11.9, 10.2, 1.4),
    },
    "human": {"test": (91.4, 90.4, 59.2, 51.1)},
}
TABLE3_COLUMNS = ("OSR", "SR", "SPL", "SFPL")

#: Table 4 (test): SR, SPL, SFPL by (vision, language).
MODALITIES = {
    (False, False): (0.6, 0.4, 0.0),
    (True, False): (9.8, 8.1, 0.5),
    (False, True): (1.8, 1.5, 0.2),
    (True, True): (11.9, 10.2, 1.4),
}

#: Table 5 (test): SR, SPL, SFPL by instruction granularity.
GRANULARITY = {
    "name": (7.3, 6.2, 0.5),
    "name_attr_rel": (6.2, 4.9, 0.7),
    "region": (6.6, 5.5, 0.8),
    "full": (11.9, 10.2, 1.4),
}

#: Table 6 (R2R, val unseen): NE, OSR, SR, SPL.
R2R = {
    "Seq2Seq": (7.81, 28.4, 21.8, None),
    "Speaker-Follower": (6.62, 43.1, 34.5, None),
    "RCM": (5.88, 51.9, 42.5, None),
    "EGP": (5.34, 65.0, 52.0, 41.0),
    "GBE": (5.20, 67.0, 53.9, 43.4),
}

#: Official challenge splits (SPEC section 7): GBE and DUET.
CHALLENGE = {
    "GBE val unseen house": {"SR": 19.52, "SPL": 13.34, "SFPL": 1.16},
    "GBE test": {"SR": 12.90, "SPL": 9.23, "SFPL": 0.45},
    "DUET test": {"SR": 33.44, "SPL": 21.42},
}
