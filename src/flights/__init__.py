"""Flight readers: images + Tello / CSV / DJI telemetry of one UAV flight."""
