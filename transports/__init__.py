"""Everything that moves bytes: CAN, mud-pulse over Zenoh, MCAP recordings."""
