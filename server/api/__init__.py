"""The HTTP and websocket edge: the REST routes (`routes/`), the `/ws` transport (`ws`), the
request and response models, the dependencies and the `Runtime` the lifespan builds.
"""
