"""The plant node's own message conversions (robot markers); these import message packages."""
