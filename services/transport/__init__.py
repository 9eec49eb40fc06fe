"""The Zenoh side of the transport: the Zenoh implementation of the interface, the router, authentication, mTLS."""
