"""The real-time loop and the user's entry point (the `reactor` command).

Imports marrs, retarget and sim; nothing imports controller.
"""
