"""MAVLink: the link layer both sides use (connections, signing, rate limits, messages as JSON) and
the ground-station services, one module per protocol (missions, commands, parameters).

May import: `common`, `planning`, `mission`.
"""
