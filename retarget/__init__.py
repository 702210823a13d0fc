"""Human pose -> robot joint targets: robot descriptions, IK with mink, hand mapping,
filtering. Imports marrs (the body model) only; no torch."""
