"""Flight controller: sensor intake, estimation, control, mixing, commander and links."""
