"""``hybridvr view``: serve a data set (or the demo) to a browser, in one process or on
every rank of an MPI job; the command line's thin hook is :func:`view`."""

from __future__ import annotations

import sys
import webbrowser

from .backend import Backend, MPIBackend, follow
from .server import ViewerServer, warn_if_exposed
from .session import ViewSession, default_state

#: The viewer's image size and samples per ray unless told (interactive, not final frames).
VIEW_SIZE = (512, 512)
VIEW_SAMPLES = 256
#: Tets of the demo data set (as ``hybridvr demo``).
DEMO_TETS = 200_000


def demo_dataset(tets=DEMO_TETS):
    """The demo tet mesh and its look (the settings ``hybridvr demo`` uses)."""
    from .. import demo
    from ..cli import DEMO_OPACITY, DEMO_ZOOM
    from ..mesh import UnstructuredMesh

    d = demo.demo_tets(target_tets=tets)
    mesh = UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"], cell_data=d["cell_data"])
    look = {"field": "density", "colormap": "turbo", "range": (0.0, 0.8), "opacity": list(DEMO_OPACITY),
            "background": (0.05, 0.05, 0.08)}
    return mesh, look, DEMO_ZOOM["tets"]


def view(data=None, *, comm=None, host="127.0.0.1", port=0, open_browser=True, token=None, source_file=None,
         scene_extra=None, save_dir=".", close_grace=3.0, zoom=1.0, demo_data=None, preview_grid="auto",
         ready=None, out=None, **settings):
    """Serve `data` (None: the demo data set) until the page closes or Ctrl-C; returns the
    exit status (130 for both, as the shell reports an interrupted command).

    Parameters
    ----------
    data : UnstructuredMesh, RectilinearGrid, CurvilinearGrid or PointCloud, optional
        With a multi-rank MPI `comm`, this rank's piece (per-rank reads as in ``render``).
    comm : MPIComm, optional
        Under mpiexec: rank 0 serves, every rank renders its piece.
    host, port : str, int
        Where to listen; 127.0.0.1 unless told (anything else prints a warning); port 0:
        a free one.
    open_browser : bool
        Open the URL in the default browser.
    token : str, optional
        The URL's token (default: random).
    source_file : str, optional
        The data file, written into saved scene files.
    scene_extra : dict, optional
        More keys for saved scene files (the reader options).
    zoom : float
        Zoom of the first camera (and of "reset") after fitting it to the data.
    demo_data : data set, optional
        The whole demo data set when `data` is (a piece of) it: the first save writes it
        as hybridvr-demo.npz for the scene file.
    preview_grid : "auto", 0 or int
        Previews while the mouse moves are rendered from the data resampled on a grid of
        this many nodes along its longest side ("auto": 64, for tet meshes of over 100 K
        tets; 0: never, previews render the data itself); see :mod:`.proxy`.
    ready : callable(ViewerServer), optional
        Called once the server listens (tests use it).
    **settings
        :class:`~.state.ViewState` fields: field, camera, colormap, opacity, range, scale,
        samples, size, sampler, opacity_field, background, unit_distance.
    """
    out = out or sys.stdout
    several = comm is not None and comm.size > 1
    if data is None:
        data, look, zoom = demo_dataset()
        demo_data = data
        if several:  # every rank built the same mesh: each renders its share
            data = data.split(comm.size)[comm.rank]
        settings = {**look, **{k: v for k, v in settings.items() if v is not None}}
    if several and comm.rank != 0:
        try:
            follow(data, comm, preview_grid)
        except KeyboardInterrupt:
            comm.comm.Abort(130)
        return 130
    backend = MPIBackend(data, comm, preview_grid) if several else Backend(data, preview_grid)
    settings = {k: v for k, v in settings.items() if v is not None}
    settings.setdefault("size", VIEW_SIZE)
    settings.setdefault("samples", VIEW_SAMPLES)
    camera_given = "camera" in settings
    state = default_state(backend, **settings)
    if zoom != 1.0 and not camera_given:
        state.camera.zoom(zoom)
    warn_if_exposed(host)

    def make_session(on_frame, on_message, on_interrupt):
        return ViewSession(backend, state, on_frame, on_message, save_dir=save_dir, source_file=source_file,
                           scene_extra=scene_extra, demo_data=demo_data, reset_zoom=zoom, on_interrupt=on_interrupt)

    def started(server):
        print(server.url, file=out, flush=True)
        if open_browser:
            webbrowser.open(server.url)
        if ready is not None:
            ready(server)

    server = ViewerServer(make_session, host=host, port=port, token=token, close_grace=close_grace)
    code = server.serve(started)
    if several:
        if server.interrupted:
            comm.comm.Abort(130)  # the other ranks may be anywhere: end them all at once
        backend.close()
    return code
