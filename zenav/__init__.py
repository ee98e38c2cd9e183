"""zenav: reactive navigation for service robots (Kang, Choi, An, Oh 2008) as Zenoh microservices."""

__version__ = "0.1.0"
