"""superb_drivers."""
