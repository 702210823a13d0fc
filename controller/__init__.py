"""The real-time loop and the user's entry point (the `reactor` command).

Imports marrs, dynamixel, retarget and sim; nothing imports controller.
"""
