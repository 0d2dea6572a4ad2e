"""Shared fixtures: one real headless GL context for the whole session (no mocks)."""
import pytest


@pytest.fixture(scope="session")
def gl_session():
    """The session's moderngl context, made the one supported way (slicer.gl.context)."""
    from slicer.gl.context import create_context
    ctx = create_context()
    yield ctx
    ctx.release()


@pytest.fixture
def ctx(gl_session):
    """The session context, checked for a clean GL error state before and after each test."""
    # Other tests create and release their own contexts (renderers, the CLI): make the
    # session's current again, as a renderer does for each frame.
    with gl_session:
        assert gl_session.error == "GL_NO_ERROR"
        yield gl_session
        assert gl_session.error == "GL_NO_ERROR"


@pytest.fixture(scope="module")
def renderer(gl_session):
    """One Renderer on the session context per test module (a module may define its own)."""
    from slicer.engine.renderer import Renderer
    with Renderer(ctx=gl_session) as r:
        yield r
