"""The LCM bus runtime: transport, typed nodes, message conversions, fault injection; imports msgs and errors only."""
