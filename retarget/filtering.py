"""The One-Euro filter on retargeted joint angles; it lives in marrs.filtering, beside the
camera landmarks that use it too."""

from marrs.filtering import OneEuroConfig, OneEuroFilter

__all__ = ["OneEuroConfig", "OneEuroFilter"]
