"""`--robot` of every command: the registry's robots (retarget/robots/) or a user's MJCF.

Kept free of imports so `reactor --help` stays fast."""

ROBOT_HELP = ("op3 (ROBOTIS OP3), g1 (Unitree G1 with Dex3 hands), h1 (Unitree H1), t1 "
              "(Booster T1), humanoid (the project's own), or path/to/robot.xml with its body "
              "map beside it (robot.body_map.json)")
