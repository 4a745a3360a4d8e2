"""Reflected images: the boundary conditions that act at the face itself (issue 11).

A mirror particle g linked to soil particle k is the reflection of k across a boundary that
lies half-way between them. Its rule depends on the condition of its boundary
(docs/boundaries.md): odd (prescribed heads, held flux limits, seeping seepage faces), even
copies (impervious, flux), copies of h (free drainage). This module holds the set-up of the
images, the flux faces' spread of q, and the switch of flux and seepage faces between flux
and limit; :class:`ImageBoundaries` is mixed into :class:`~sphpetsc.problem.SeepageProblem`.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..errors import InputError
from ..scene.conditions import Flux, FreeDrainage, PrescribedHead, SeepageFace
from .state import State

__all__ = ["ImageBoundaries"]


class ImageBoundaries:
    """The image (reflected-copy) boundary conditions of a :class:`SeepageProblem`."""

    def _setup_reflected(self) -> None:
        r"""Reflected images (collective). A mirror particle g linked to soil particle k is
        the reflection of k across a boundary that lies half-way between them, at the face
        point :math:`x_f` (:meth:`_face_points`). Its rule depends on the condition of its
        boundary:

        * prescribed head: the antisymmetric value :math:`H_g = 2 H_b(x_f, t) - H_k`, so that
          the SPH interpolation of H passes through :math:`H_b` at the boundary itself (exact
          for a linear H); its k_r is that of its own head (``reflect``);
        * flux at a limit (ponding, drying; ``face_held``, see :meth:`update_surface`): the
          same with :math:`H_b = h_{lim} + z_f`;
        * no condition, or a flux: a copy of H and k (eq. 74; even; ``mirror_copy``);
        * free drainage: a copy of h and k (``drain``).

        The soil particles next to the boundary are free particles with their full volume,
        so the particle volumes tile the domain."""
        p, comm = self.p, self.comm
        self.reflect = np.zeros(p.n_local, bool)
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                self.reflect[idx] = self.mirror[idx]
        #: reflected prescribed heads exist somewhere: a global fact (fixed_values scatters)
        self.has_reflect = bool(comm.allreduce(int(self.reflect.any()), op=MPI.MAX))
        #: flux images held at a limit act as reflected heads of the limit (dynamic)
        self.face_held = np.zeros(p.n_local, bool)
        self.face_value = np.zeros(p.n_local)
        self._seep_images = np.zeros(p.n_local, bool)  # images of a seepage face
        #: free-drainage images: copy h (not H) and k of their soil particle (unit gradient)
        self.drain = np.zeros(p.n_local, bool)
        for bname, cond, idx in self.bc:
            if isinstance(cond, FreeDrainage):
                soil = comm.allreduce(int((~self.mirror[idx]).sum()))  # collective decision
                if soil:
                    raise InputError(f"free drainage on {bname!r}: it acts on reflected copies "
                                     f"(a column's images, or layers={{seg: 'reflected'}}); "
                                     f"{soil} selected particle(s) are soil particles")
                self.drain[idx] = True
        self.has_drain = bool(comm.allreduce(int(self.drain.any()), op=MPI.MAX))
        self._xl = self._face_all = None
        self._shift_m = np.zeros(int(self.mirror.sum()))
        if self._mirror_scatter is not None:  # mirror particles exist: a scene fact
            self._xl = self._link_coordinates()
            self._face_all = self._face_points(self._xl, self.mirror)  # mirror order
            if self.has_drain:  # H_m = H_k - z_k + z_m
                gz_link = self._xl[:, -1] if self.scene.gravity else np.zeros(len(self._xl))
                dm = self.drain[self.mirror]
                self._shift_m[dm] = self.gravity_z[self.drain] - gz_link[dm]
        self._setup_flux_images()
        self._setup_junctions()

    def _setup_junctions(self) -> None:
        r"""The pairs that cross a face where odd and even images meet (collective).

        A soil particle a and an image g = R(b) of soil particle b (R: the reflection that made
        g, across a segment or through a corner) exchange
        :math:`F_{ag} = V_a W_{ag} \bar k_{ag} (H_g - H_a)`; its *partner* pair is (b, R(a)),
        the same pair seen from the other side of the face. For two copies (an impervious
        face) the two cancel exactly on a lattice; for two odd images both are booked as
        water through the face. Where the face's condition changes between b's and a's
        images (tail water and a dry seepage face, a seeping and a dry part), g copies while
        R(a) is odd: the two together are :math:`2 V_a W_{ag} \bar k (H_b(a) - H_a)`, the
        Dirichlet exchange of a with its own face point, so :math:`F_{ag}` is booked with
        R(a)'s condition (:meth:`junction_exchange`) and no water crosses the dry part.
        Found here: the pairs (a, g) with a partner image R(a) != g. The image table is
        gathered on every rank (O(perimeter) entries, not O(N))."""
        p, comm = self.p, self.comm
        self._junction = None
        if self._mirror_scatter is None or p.dim != 2:
            return  # no images, or a column (a face is a point: no junction)
        from scipy.spatial import cKDTree

        g_loc = np.flatnonzero(self.mirror)
        xg, xl = p.x[g_loc], self._xl
        rows = np.concatenate(comm.allgather(p.rows[g_loc].astype(np.int64)))
        Xg = np.concatenate(comm.allgather(xg)) if len(rows) else np.zeros((0, 2))
        Xl = np.concatenate(comm.allgather(xl)) if len(rows) else np.zeros((0, 2))
        if not len(rows):
            return
        m = 0.5 * (Xg + Xl)
        d = Xg - Xl
        dist = np.hypot(d[:, 0], d[:, 1])
        dom = getattr(self.scene, "domain", None)
        scale = float(np.sqrt(np.median(p.volume))) if p.n_local else 0.0
        scale = comm.allreduce(scale, op=MPI.MAX)
        tol = 1e-8 * max(scale, 1e-300)
        corner = np.zeros(len(rows), bool)
        if dom is not None and hasattr(dom, "edge_start"):
            verts = np.asarray(dom.edge_start)
            dv = np.hypot(*(m[:, None, :] - verts[None, :, :]).transpose(2, 0, 1))
            corner = (dv < tol).any(axis=1)
        # which condition each image carries, and whether its rule can switch: pairs whose
        # image and partner always follow one rule never cross a junction
        kind = np.full(p.n_local, -1, np.int64)
        switch = np.zeros(p.n_local, bool)
        for ib, (_b, cond, idx) in enumerate(self.bc):
            kind[idx] = ib
            switch[idx] = isinstance(cond, (SeepageFace, Flux))
        kind_all = np.concatenate(comm.allgather(kind[g_loc]))
        switch_all = np.concatenate(comm.allgather(switch[g_loc]))
        tree = cKDTree(Xg)
        hmax = comm.allreduce(float(p.h.max(initial=0.0)), op=MPI.MAX)
        soil = np.flatnonzero(~self.mirror)
        near = tree.query_ball_point(p.x[soil], r=2.0 * hmax * (1 + 1e-9)) if len(soil) else []
        cnt = np.array([len(c) for c in near], np.int64)
        a_rows = np.repeat(soil, cnt) if len(soil) else np.zeros(0, np.int64)
        g_pos = (np.concatenate([np.asarray(c, np.int64) for c in near]) if cnt.sum()
                 else np.zeros(0, np.int64))
        xa = p.x[a_rows]
        mj, dj = m[g_pos], d[g_pos]
        n = dj / dist[g_pos, None] if len(g_pos) else dj
        line = xa - 2.0 * ((xa - mj) * n).sum(axis=1)[:, None] * n
        ra = np.where(corner[g_pos, None], 2.0 * mj - xa, line)
        dd, p_pos = tree.query(ra) if len(ra) else (np.zeros(0), np.zeros(0, np.int64))
        p_pos = np.asarray(p_pos, np.int64)
        ok = (dd < tol) & (p_pos != g_pos)
        ok &= (kind_all[g_pos] != kind_all[np.minimum(p_pos, len(rows) - 1)]) | \
            switch_all[g_pos] | switch_all[np.minimum(p_pos, len(rows) - 1)]
        a_rows, g_pos, p_pos = a_rows[ok], g_pos[ok], p_pos[ok]
        # V_a W_c[a, g] for every component (0 where the pair is not in the pattern)
        w = {}
        for c in self.ops.components:
            W = self.ops.W[c]
            vals = np.zeros(len(a_rows))
            for i, (a, j) in enumerate(zip(a_rows, g_pos)):
                vals[i] = W.getValue(int(p.rows[a]), int(rows[j]))
            w[c] = p.volume[a_rows] * vals if len(a_rows) else vals
        keep = np.zeros(len(a_rows), bool)
        for v in w.values():
            keep |= v != 0.0
        self._junction = {"a": a_rows[keep], "g": g_pos[keep], "partner": p_pos[keep],
                          "w": {c: v[keep] for c, v in w.items()}, "n_images": len(rows),
                          "local": g_loc}
        if not comm.allreduce(int(keep.sum())):
            self._junction = None  # no image has a partner: the same on every rank

    def junction_exchange(self, st: State, held: np.ndarray) -> np.ndarray:
        r"""Water booked on each owned image for the pairs of :meth:`_setup_junctions`
        whose image copies (not ``held``) while the partner image is ``held`` (collective;
        per owned particle, non-zero only on held images). ``st`` must carry the images'
        H and k (:meth:`_mirror`)."""
        p, comm = self.p, self.comm
        out = np.zeros(p.n_local)
        J = self._junction
        if J is None:
            return out
        loc = J["local"]
        H_all = np.concatenate(comm.allgather(st.H[loc]))
        kr_all = np.concatenate(comm.allgather(st.kr[loc]))
        held_all = np.concatenate(comm.allgather(held[loc]))
        ksat_all = np.concatenate(comm.allgather(self.ksat[loc]))
        a, g, part = J["a"], J["g"], J["partner"]
        use = ~held_all[g] & held_all[part]
        f = np.zeros(len(a))
        for c, wc in J["w"].items():
            fac = 1.0 if c[0] == c[1] else 2.0
            ka = st.kr[a] * self.ksat[a, c[0], c[1]]
            kg = kr_all[g] * ksat_all[g, c[0], c[1]]
            f += 0.5 * fac * wc * (ka + kg) * (H_all[g] - st.H[a])
        bins = np.zeros(J["n_images"])
        np.add.at(bins, part[use], f[use])
        bins = comm.allreduce(bins)
        start = comm.exscan(len(loc)) or 0
        out[loc] = bins[start:start + len(loc)]
        return out

    @property
    def mirror_copy(self) -> np.ndarray:
        """Images that copy their soil particle (H and k; h and k for free drainage)."""
        return self.mirror & ~self.reflect & ~self.face_held

    @property
    def odd(self) -> np.ndarray:
        """Images holding 2 H_b - H_k: reflected prescribed heads and held flux faces."""
        return self.reflect | self.face_held

    @property
    def has_odd(self) -> bool:
        """Odd images may exist (a global fact: reflected heads, or a switching flux face)."""
        return self.has_reflect or self.has_surface

    def _link_coordinates(self) -> np.ndarray:
        """Coordinates of the soil particle each mirror particle links to (mirror order;
        collective)."""
        p = self.p
        xl = np.zeros((int(self.mirror.sum()), p.dim))
        for m in range(p.dim):
            self._g.getArray()[:] = p.x[:, m]
            self._mirror_scatter.scatter(self._g, self._mirror_buf)
            xl[:, m] = self._mirror_buf.getArray(readonly=True)
        return xl

    def _image_segments(self, which: np.ndarray) -> list:
        """(segment, image indices) of the images in ``which`` whose boundary is a
        DomainScene layer ``<segment>_layers`` (their face is then that segment's line)."""
        dom = getattr(self.scene, "domain", None)
        out = []
        if dom is None or not hasattr(dom, "boundary_names"):
            return out
        for bname, _cond, idx in self.bc:
            seg = bname[:-len("_layers")] if bname.endswith("_layers") else None
            if seg in dom.boundary_names:
                out.append((dom.boundary(seg), idx[which[idx]]))
        return out

    def _face_points(self, xl: np.ndarray, which: np.ndarray) -> np.ndarray:
        r"""The boundary point an image of ``which`` reflects about: half-way to its soil
        particle, :math:`x_f = (x_g + x_k)/2`; for the images of a DomainScene segment the
        foot of the soil particle on the segment's line (the same point for an image across
        the segment; for a corner image, the point of the face whose condition it carries)."""
        p = self.p
        g = np.flatnonzero(which)
        xf = 0.5 * (p.x[g] + xl)
        pos = np.full(p.n_local, -1)
        pos[g] = np.arange(len(g))
        for seg, idx in self._image_segments(which):
            if not len(idx):
                continue
            j = pos[idx]
            foot, _depth = _foot_on_lines(xf[j], xl[j], *seg.edges())
            xf[j] = foot
        return xf

    def _setup_flux_images(self) -> None:
        r"""A :class:`Flux` on reflected copies (collective): the images copy H and k of their
        soil particles (an even continuation: no water crosses the face through the pairs),
        and the flux enters as a source spread over the soil particles next to the face by
        the operator itself. With ψ the signed distance to the face (outward), the even
        copies give ψ_g = −d_g where the linear continuation has +d_g; the difference of the
        two SPH Laplacians,

        .. math:: \rho_i = 2 \sum_{g} W_{ig}\, d_g \;\;(\ge 0), \qquad
                  s_i = q\, c\, \rho_i, \quad c = A \big/ \textstyle\sum_j V_j \rho_j ,

        is the source that makes the even continuation act as a flux q through the face
        (exact for a linear head; the total is q A exactly, with A the face's measure: 1 per
        unit area in 1D, the segment's length for a DomainScene layer, else the discrete
        Σ V ρ). Image g's share of the face is :math:`a_g = 2 c\, d_g \sum_i V_i W_{ig}`.
        With ponding (h_max) or a drying limit (h_min) the face switches, image by image in
        2D and as a whole in 1D, to a reflected head of the limit (:meth:`update_surface`).
        ``self.flux_src[name]`` holds s/q per soil particle with every image free."""
        p, comm = self.p, self.comm
        self.flux_src, self.face_cells, self.flux_measure, self._fimg = {}, {}, {}, {}
        on_images = [(b, c, idx) for b, c, idx in self.bc if isinstance(c, (Flux, SeepageFace))]
        flags = [comm.allreduce(int(self.mirror[idx].any()), op=MPI.MAX)
                 for _, _, idx in on_images]  # one reduction per Flux: the same on every rank
        todo = [bc for bc, f in zip(on_images, flags) if f]
        #: some flux on reflected copies can switch to a limit: a global fact
        self.has_surface = any(_switching(c) for _, c, _ in todo)
        self._surface_held = {}  # condition -> global number of held images
        #: (t, face, state) whenever a switching face changed state (same on every rank)
        self.surface_events = []
        if not todo:
            return
        xl = self._xl
        pos = np.full(p.n_local, -1)
        pos[self.mirror] = np.arange(int(self.mirror.sum()))
        vsoil = p.global_vector(np.where(self.mirror, 0.0, p.volume))
        colsum = p.global_vector()
        self._lap_transpose(vsoil, colsum)  # sum_i V_i W_ig over soil rows i
        for bname, cond, idx in todo:
            img = idx[self.mirror[idx]]
            bad = comm.allreduce(int(len(idx) != len(img)))
            if bad:
                raise InputError(f"flux on {bname!r}: mix of image and soil particles; a flux on "
                                 f"reflected copies selects only the images")
            which = np.zeros(p.n_local, bool)
            which[img] = True
            depth = 0.5 * np.linalg.norm(p.x[img] - xl[pos[img]], axis=1)
            # outward unit normal: from the soil particle to its image (across the face)
            normal = (p.x[img] - xl[pos[img]]) / np.maximum(2.0 * depth, 1e-300)[:, None]
            area = 1.0 if p.dim == 1 else None
            for seg, sidx in self._image_segments(which):
                j = np.searchsorted(img, sidx)
                foot_j, depth_j = _foot_on_lines(0.5 * (p.x[sidx] + xl[pos[sidx]]), p.x[sidx],
                                                 *seg.edges())
                depth[j] = depth_j  # to the face line (a corner image: to its own face)
                normal[j] = (p.x[sidx] - foot_j) / np.maximum(depth_j, 1e-300)[:, None]
                area = float(sum(line.length for line in seg.lines))
            d = np.zeros(p.n_local)
            d[img] = depth
            r = self._spread(d)
            total = comm.allreduce(float((p.volume * r).sum()))
            if not total > 0.0:
                raise InputError(f"{cond.kind} on {bname!r}: its images reach no soil particle")
            c = (area if area is not None else total) / total
            self.flux_src[bname] = r * c
            self.flux_measure[bname] = (area, total)  # the face's measure, the discrete one
            share = 2.0 * c * depth * colsum.getArray(readonly=True)[img]
            # the outward normal's z component (gravity's part of ∂h/∂n; 0 without gravity)
            nz = normal[:, -1] if self.scene.gravity else np.zeros(len(img))
            self._fimg[bname] = dict(img=img, d=d, c=c, share=share, nz=nz, depth=depth,
                                     src=self.flux_src[bname])
            if isinstance(cond, SeepageFace):
                self._seep_images[img] = True
            self._surface_held[bname] = 0
            # face cells: soil particles whose image lies within 0.6 of their size of the face
            first = np.zeros(int(self.mirror.sum()))
            size = p.volume[img] ** (1.0 / p.dim)
            first[pos[img]] = (depth < 0.6 * size).astype(float)
            self._mirror_buf.getArray()[:] = first
            hit = p.global_vector()
            self._mirror_scatter.scatter(self._mirror_buf, hit, PETSc.InsertMode.ADD_VALUES,
                                         PETSc.ScatterMode.REVERSE)
            self.face_cells[bname] = np.flatnonzero(hit.getArray(readonly=True) > 0.0)
            hit.destroy()

    def _lap_transpose(self, v: PETSc.Vec, out: PETSc.Vec):
        """out = (Σ_m W_mm)^T v: the isotropic Laplacian weights, transposed (collective)."""
        if self.ops.laplacian_only:
            self.ops.W[self.ops.components[0]].multTranspose(v, out)
            return
        tmp = out.duplicate()
        out.zeroEntries()
        for m in range(self.p.dim):
            self.ops.W[(m, m)].multTranspose(v, tmp)
            out.axpy(1.0, tmp)
        tmp.destroy()

    def _spread(self, d: np.ndarray) -> np.ndarray:
        """ρ = 2 (Σ_m W_mm) d on the soil particles (collective; see _setup_flux_images)."""
        p = self.p
        dv = p.global_vector(d)
        rho = p.global_vector()
        tmp = None
        if self.ops.laplacian_only:
            self.ops.W[self.ops.components[0]].mult(dv, rho)
        else:
            tmp = p.global_vector()
            rho.zeroEntries()
            for m in range(p.dim):
                self.ops.W[(m, m)].mult(dv, tmp)
                rho.axpy(1.0, tmp)
        r = 2.0 * rho.getArray(readonly=True).copy()
        r[self.mirror] = 0.0
        for v in (dv, rho, tmp):  # collective, like the products above
            if v is not None:
                v.destroy()
        return r

    def _image_exchange(self, st: State, held: np.ndarray) -> np.ndarray:
        r"""Water each image in ``held`` sends into the soil particles per unit time (owned
        images; collective): :math:`e_g = \sum_{i\,\text{soil}} V_i W_{ig} \bar k_{ig}
        (H_g - H_i)` in the arithmetic-mean split of eq. (57), from transposed products."""
        p = self.p
        vs = np.where(self.mirror, 0.0, p.volume)
        e = np.zeros(p.n_local)
        if getattr(self, "_ie_vecs", None) is None:  # kept: every call is collective
            # (a dropped petsc4py Vec is not freed until PETSc.garbage_cleanup)
            self._ie_vecs = [p.global_vector() for _ in range(2)]
        v = self._ie_vecs
        for c in self.ops.components:
            fac = 1.0 if c[0] == c[1] else 2.0
            kc = st.kr * self.ksat[:, c[0], c[1]]
            W = self.ops.W[c]
            cols = []
            for w in (vs, vs * st.H, vs * kc, vs * kc * st.H):
                v[0].getArray()[:] = w
                W.multTranspose(v[0], v[1])
                cols.append(v[1].getArray(readonly=True).copy())
            a, b, cc, dd = cols
            e += 0.5 * fac * (kc * st.H * a - kc * b + st.H * cc - dd)
        return np.where(held, e, 0.0)

    def update_surface(self, t: float, h: np.ndarray, *, release: bool = True) -> int:
        r"""Switch the flux faces on reflected copies between flux and limit (collective);
        returns the number of images that changed (the same on every rank).

        The test is the one HYDRUS makes at its surface node, posed at the face: with the
        face held at the limit (its images reflected heads of h_max for rain, h_min for
        evaporation) the soil would exchange e through it; the face is held when that is
        less than the prescribed flux can be: :math:`e < q a` for rain (ponding: the soil
        cannot take q), :math:`e > q a` for evaporation (the soil cannot give |q|), with a
        the face's share; otherwise the flux acts. The same soil state always gives the same
        answer (no chatter between the two). In 1D the face switches as a whole (sums over
        its images on every rank), in 2D image by image. ``release=False`` keeps held
        images held (the implicit sweeps' hysteresis)."""
        if not self.has_surface:
            return 0
        p, comm = self.p, self.comm
        pos = np.full(p.n_local, -1)
        pos[self.mirror] = np.arange(int(self.mirror.sum()))
        self._g.getArray()[:] = h + self.gravity_z
        self._mirror_scatter.scatter(self._g, self._mirror_buf)
        Hk = self._mirror_buf.getArray(readonly=True).copy()
        gzf_all = self._face_all[:, -1] if self.scene.gravity else np.zeros(len(Hk))
        changed = 0
        for bname, cond, idx in self.bc:
            f = self._fimg.get(bname)
            if f is None or not _switching(cond):
                continue
            img = f["img"]
            if isinstance(cond, SeepageFace):  # q = 0: seeps where water leaves at h_max
                q, lim = 0.0, cond.h_max
            else:
                q = self._q(bname, cond, t)
                lim = (cond.h_max if (cond.ponding and q > 0) else
                       cond.h_min if (cond.h_min is not None and q < 0) else None)
            held = self.face_held[img]
            if comm.allreduce(int(lim is not None)):  # the same on every rank (q is global)
                # the exchange with the face at the limit, from this soil state
                j = pos[img]
                trial = h.copy()
                trial[img] = 2.0 * (lim + gzf_all[j]) - Hk[j] - self.gravity_z[img]
                keep = self.face_held[img].copy()
                self.face_held[img] = True  # so that _mirror leaves the trial images alone
                st = self.state(trial)
                self._mirror(st, self._H)
                e = self._image_exchange(st, self.face_held & np.isin(
                    np.arange(p.n_local), img))[img]
                self.face_held[img] = keep
                a = f["share"]
                if p.dim == 1:
                    sums = comm.allreduce(np.array([float(e.sum()), float(a.sum())]))
                    e, a = np.full(len(img), sums[0]), np.full(len(img), sums[1])
                else:  # the images of one face point (a lattice column) switch together
                    e, a = self._face_point_sums(self._face_all[j], e, a)
                hold = (e < q * a) if q >= 0 else (e > q * a)
            else:
                hold = np.zeros(len(img), bool)
            new = hold if release else (hold | held)
            changed += int((new != held).sum())
            self.face_held[img] = new
            self.face_value[img] = np.where(new, lim if lim is not None else 0.0, 0.0)
        n = comm.allreduce(changed)
        if n:
            for bname in self._fimg:
                self._surface_held[bname] = comm.allreduce(
                    int(self.face_held[self._fimg[bname]["img"]].sum()))
                self._refresh_source(bname)
        return n

    def record_surface(self, t: float):
        """Append (t, face, state) to ``surface_events`` for each face whose state changed
        since the last call (collective; called after accepted steps)."""
        if not self.has_surface:
            return
        now = self.surface_state()
        last = getattr(self, "_surface_last", None) or {
            b: {"state": "flux"} for b in now}
        for b, st in now.items():
            if st["state"] != last.get(b, {}).get("state"):
                self.surface_events.append([float(t), b, st["state"]])
        self._surface_last = now

    def _face_point_sums(self, xf: np.ndarray, e: np.ndarray, a: np.ndarray):
        """Sums of e and a over the images that share a face point (over all ranks), back
        at each image (collective). On a lattice the images of one column of soil particles
        share the foot of the column; a switch decided image by image would leave a column
        half reflected and half copied, which no Newton iteration converges from (measured:
        the Muskat dam at dx 0.06 stalled at lambda = 0.1 after its first switch)."""
        comm = self.comm
        scale = max(float(np.abs(self._face_all).max(initial=0.0)), 1.0) * 1e-9
        keys = np.round(xf / scale).astype(np.int64)
        allk = np.concatenate(comm.allgather(keys)) if comm.size > 1 else keys
        alle = np.concatenate(comm.allgather(e)) if comm.size > 1 else e
        alla = np.concatenate(comm.allgather(a)) if comm.size > 1 else a
        if not len(allk):
            return e, a
        uniq, inv = np.unique(allk, axis=0, return_inverse=True)
        inv = inv.ravel()
        se = np.bincount(inv, weights=alle, minlength=len(uniq))
        sa = np.bincount(inv, weights=alla, minlength=len(uniq))
        start = sum(comm.allgather(len(keys))[:comm.rank]) if comm.size > 1 else 0
        mine = inv[start:start + len(keys)]
        return se[mine], sa[mine]

    def _refresh_source(self, bname: str):
        """The flux source of a face with some images held: only the free images spread q
        (collective; called when the held set changed)."""
        f = self._fimg[bname]
        if self._surface_held[bname] == 0:
            f["src"] = self.flux_src[bname]
            return
        d = f["d"].copy()
        d[self.face_held] = 0.0
        f["src"] = self._spread(d) * f["c"]

    def surface_snapshot(self) -> tuple:
        """The held flux-face images and their values (to restore after a failed step)."""
        return self.face_held.copy(), self.face_value.copy()

    def surface_restore(self, snap: tuple):
        """Restore :meth:`surface_snapshot` (collective when the scene has switching faces)."""
        if not self.has_surface:
            return
        self.face_held[:], self.face_value[:] = snap
        for bname in self._fimg:
            self._surface_held[bname] = self.comm.allreduce(
                int(self.face_held[self._fimg[bname]["img"]].sum()))
            self._refresh_source(bname)

    def surface_state(self) -> dict:
        """Per switching flux face: held images and their count (global; for summaries)."""
        out = {}
        for bname, cond, _idx in self.bc:
            f = self._fimg.get(bname)
            if f is None or not _switching(cond):
                continue
            img = f["img"]
            held = self.face_held[img]
            vals = self.face_value[img][held]
            n = self.comm.allreduce(np.array([int(held.sum()), len(img),
                                              int((vals >= cond.h_max).sum())], np.int64))
            if isinstance(cond, SeepageFace):
                state = ("dry" if n[0] == 0 else "seeping" if n[0] == n[1] else
                         f"seeping on {n[0]} of {n[1]} images")
            else:
                state = ("flux" if n[0] == 0 else
                         ("ponded" if n[2] == n[0] else "drying limit") if n[0] == n[1] else
                         "partly held")
            out[bname] = {"state": state, "held_images": int(n[0]), "images": int(n[1])}
        return out

    def surface_rejected_rate(self, st: State, t: float) -> float:
        """See :meth:`surface_rates` (the first of its numbers)."""
        return self.surface_rates(st, t)[0]

    def surface_rates(self, st: State, t: float) -> tuple[float, float, float]:
        r"""The part of the prescribed flux the held faces do not pass (collective): Σ over
        held images of :math:`q a_g - e_g` (> 0: rain that runs off; < 0: evaporation the
        soil cannot supply). Booked as ``runoff`` (prescribed minus actual flux). Also the
        water the held images send in, Σ e_g (part of Σ V div: not a scheme source)."""
        if not self.has_surface:
            return 0.0, 0.0, 0.0
        if not self.comm.allreduce(int(self.face_held.any())):
            return 0.0, 0.0, 0.0
        self._mirror(st, self._H)
        e = self._image_exchange(st, self.face_held)
        # and the junction pairs whose partner is a held image (_setup_junctions)
        e += np.where(self.face_held,
                      self.junction_exchange(st, self.reflect | self.face_held | self.drain), 0.0)
        local = np.zeros(3)  # runoff, seepage_out, water in through held images
        for bname, cond, _idx in self.bc:
            f = self._fimg.get(bname)
            if f is None:
                continue
            held = self.face_held[f["img"]]
            ein = float(e[f["img"]][held].sum())
            if isinstance(cond, SeepageFace):
                local += [0.0, -ein, ein]
            else:
                q = self._q(bname, cond, t)
                local += [float((q * f["share"] * held).sum()) - ein, 0.0, ein]
        tot = self.comm.allreduce(local)
        return float(tot[0]), float(tot[1]), float(tot[2])

    def odd_heads(self, t: float, h: np.ndarray) -> np.ndarray:
        """The heads of the odd images (:attr:`odd`, index order) for the soil heads in ``h``
        (collective when the scene may have any; see :meth:`_setup_reflected`)."""
        if not self.has_odd:
            return np.zeros(0)
        self._g.getArray()[:] = h + self.gravity_z
        self._mirror_scatter.scatter(self._g, self._mirror_buf)
        odd = self.odd
        sel = odd[self.mirror]
        Hk = self._mirror_buf.getArray(readonly=True)[sel]
        g = np.flatnonzero(odd)
        xf = self._face_all[sel]
        gzf = xf[:, -1] if self.scene.gravity else np.zeros(len(g))
        Hf = np.zeros(len(g))
        pos = np.full(self.p.n_local, -1)
        pos[g] = np.arange(len(g))
        for _, cond, idx in self.bc:
            if isinstance(cond, PrescribedHead):
                j = pos[idx[self.reflect[idx]]]
                if len(j):
                    Hf[j] = cond.value(t, gzf[j], xf[j]) + gzf[j]
        j = pos[self.face_held]
        Hf[j] = self.face_value[self.face_held] + gzf[j]
        return 2.0 * Hf - Hk - self.gravity_z[g]

    def reflected_heads(self, t: float, h: np.ndarray) -> np.ndarray:
        """Alias of :meth:`odd_heads` (the reflected prescribed heads and held faces)."""
        return self.odd_heads(t, h)


def _foot_on_lines(points: np.ndarray, soil: np.ndarray, a: np.ndarray, b: np.ndarray):
    """For each point, the line of the edge a[e] -> b[e] nearest to it: the foot of ``soil``
    (the soil particle) on that line and the distance of ``soil`` to it."""
    t = b - a
    ln = np.hypot(t[:, 0], t[:, 1])
    t = t / ln[:, None]
    rel = points[:, None, :] - a[None, :, :]
    s = np.einsum("pek,ek->pe", rel, t)
    sc = np.clip(s, 0.0, ln[None, :])
    near = a[None] + sc[..., None] * t[None]
    e = np.argmin(np.linalg.norm(points[:, None, :] - near, axis=2), axis=1)
    te, ae = t[e], a[e]
    sf = np.einsum("pk,pk->p", soil - ae, te)
    foot = ae + sf[:, None] * te
    n = np.stack([te[:, 1], -te[:, 0]], axis=1)
    depth = np.abs(np.einsum("pk,pk->p", soil - ae, n))
    return foot, depth


def _switching(cond) -> bool:
    """A condition on reflected copies that switches at the face (flux limits, seepage)."""
    return isinstance(cond, SeepageFace) or (isinstance(cond, Flux) and (
        cond.ponding or cond.h_min is not None))
