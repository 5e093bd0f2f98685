"""Security without Zenoh: a private PKI (certificates per service), the TLS configs that
use it, and the access control of who may publish what."""
