"""Shared contract of the heart tracking graph: topic names, QoS, message conversions, lockstep timing and input synchronisation, parameter, stats and main() helpers."""
