"""The desktop window: live plots, the schedule, tuning, start/stop, status.

Tk + matplotlib (TkAgg). The control loop runs in :class:`~.live.LiveRun`'s
worker thread; this window polls its ring buffer and status every
``POLL_MS`` and never calls into the loop directly, so a slow redraw can
never delay a sample.
"""

from __future__ import annotations

import io
import os
import sys
import tkinter as tk
from collections.abc import Callable
from pathlib import Path
from tkinter import filedialog, messagebox, ttk
from typing import Any

from matplotlib.backends.backend_tkagg import FigureCanvasTkAgg
from matplotlib.figure import Figure

from ..errors import ThermoCasadiError
from ..safepath import write_atomic
from .labels import labels_for, now_text
from .live import GUI_CONTROLLERS, LiveRun

POLL_MS = 200
WINDOWS_S = ("30", "60", "120", "300", "900")


class App:
    """The main window over a :class:`LiveRun`.

    Parameters
    ----------
    root
        The Tk root window.
    live
        The run manager.
    window_s
        Initial length of the scrolling plot window.
    dialogs
        Show a message box on a safety trip (off for automated screenshots).
    """

    def __init__(self, root: tk.Tk, live: LiveRun, window_s: float = 60.0, dialogs: bool = True) -> None:
        self.root = root
        self.live = live
        self.dialogs = dialogs
        self._last_state = "idle"
        self._pending: set[str] = set()  # ids of our `after` callbacks, cancelled on close
        self.closed = False
        self._shot_pending = False
        self._fields_iid: str | None = None  # the row whose step the °C / hold fields show
        self._quit_requested = False
        #: What went wrong in an automated screenshot (the exit status is 1 then).
        self.failure: str | None = None
        root.title(f"thermo_casadi — {live.device}")
        root.geometry("1280x780")
        root.protocol("WM_DELETE_WINDOW", self.on_close)
        root.columnconfigure(0, weight=1)
        root.rowconfigure(0, weight=1)
        self.window_var = tk.StringVar(value=str(int(window_s)))
        #: Names and units from the board's channels (the DAQ board's: the window's words as before).
        self.labels = labels_for(live.channels)
        self._build_plot()
        self._build_panel()
        self.status_var = tk.StringVar(value="idle")
        self.status = ttk.Label(root, textvariable=self.status_var, anchor="w", relief="sunken", padding=4)
        self.status.grid(row=1, column=0, columnspan=2, sticky="ew")
        self.banner = tk.Label(root, text="", fg="white", bg="#b00020", font=("TkDefaultFont", 12, "bold"))
        self.refresh_schedule()
        self._prefill_gains()
        self.after(POLL_MS, self.poll)

    def after(self, delay_ms: int, callback: Callable[[], Any]) -> str:
        """``root.after`` that remembers the callback, so closing the window can cancel it."""

        def fire() -> None:
            self._pending.discard(ident)
            if not self.closed:
                callback()

        ident = self.root.after(delay_ms, fire)
        self._pending.add(ident)
        return ident

    # -- layout ------------------------------------------------------------------------
    def _build_plot(self) -> None:
        self.figure = Figure(figsize=(8, 6), layout="constrained")
        self.ax_t, self.ax_v = self.figure.subplots(2, 1, sharex=True)
        (self.line_sp,) = self.ax_t.plot([], [], color="tab:orange", lw=1.2, label="set point")
        lab = self.labels
        (self.line_t,) = self.ax_t.plot([], [], color="tab:blue", lw=1.0, label=lab.output)
        (self.line_v,) = self.ax_v.plot(
            [], [], color="tab:red", lw=1.0, drawstyle="steps-post", label=lab.input
        )
        self.ax_q = self.ax_v.twinx()
        (self.line_q,) = self.ax_q.plot([], [], color="tab:gray", lw=0.8, alpha=0.7, label="q (model input)")
        self.ax_t.set_ylabel("temperature (°C)")
        self.ax_t.set_title("temperature and set point")
        self.ax_v.set_ylabel(lab.input_axis)
        self.ax_q.set_ylabel(lab.q_axis)
        self.ax_v.set_xlabel("time (s)")
        self.ax_v.set_title("controller output")
        for ax in (self.ax_t, self.ax_v):
            ax.grid(True, alpha=0.3)
        self.ax_t.legend(loc="lower right")
        self.ax_v.legend(handles=[self.line_v, self.line_q], loc="upper right")
        self.canvas = FigureCanvasTkAgg(self.figure, master=self.root)
        self.canvas.get_tk_widget().grid(row=0, column=0, sticky="nsew")

    def _build_panel(self) -> None:
        panel = ttk.Frame(self.root, padding=6)
        panel.grid(row=0, column=1, sticky="ns")
        # run controls
        run = ttk.LabelFrame(panel, text="Run", padding=4)
        run.pack(fill="x")
        ttk.Button(run, text="Start", command=self.on_start).grid(row=0, column=0, sticky="ew")
        ttk.Button(run, text="Stop", command=self.on_stop).grid(row=0, column=1, sticky="ew")
        tk.Button(
            run,
            text="EMERGENCY STOP",
            bg="#b00020",
            fg="white",
            activebackground="#ff1744",
            command=self.on_emergency,
        ).grid(row=1, column=0, columnspan=2, sticky="ew", pady=2)
        self.fan_var = tk.StringVar(value="auto")
        fan = ttk.Frame(run)
        fan.grid(row=2, column=0, columnspan=2, sticky="w")
        if self.live.channels.fan:  # a board without a fan (a TCLab) gets no fan switch
            ttk.Label(fan, text="Fan:").pack(side="left")
            for text, value in (("auto", "auto"), ("on", "on"), ("off", "off")):
                ttk.Radiobutton(fan, text=text, value=value, variable=self.fan_var, command=self.on_fan).pack(
                    side="left"
                )
        ttk.Label(run, text="Plot window (s):").grid(row=3, column=0, sticky="w")
        ttk.Combobox(run, values=WINDOWS_S, textvariable=self.window_var, width=6, state="readonly").grid(
            row=3, column=1, sticky="w"
        )
        # current values
        values = ttk.LabelFrame(panel, text="Now", padding=4)
        values.pack(fill="x", pady=4)
        self.values_var = tk.StringVar(value="-")
        ttk.Label(values, textvariable=self.values_var, font=("TkFixedFont", 10), justify="left").pack(
            anchor="w"
        )
        # schedule
        sched = ttk.LabelFrame(panel, text="Schedule", padding=4)
        sched.pack(fill="both", expand=True)
        self.tree = ttk.Treeview(sched, columns=("step", "temp", "hold"), show="headings", height=10)
        for col, text, width in (("step", "step", 150), ("temp", "°C", 60), ("hold", "hold s", 60)):
            self.tree.heading(col, text=text)
            self.tree.column(col, width=width, anchor="w" if col == "step" else "e")
        self.tree.tag_configure("running", background="#ffe082")
        self.tree.grid(row=0, column=0, columnspan=4, sticky="nsew")
        self.tree.bind("<<TreeviewSelect>>", self.on_select)
        self.temp_var, self.hold_var = tk.StringVar(value="72"), tk.StringVar(value="10")
        ttk.Label(sched, text="°C").grid(row=1, column=0, sticky="e")
        ttk.Entry(sched, textvariable=self.temp_var, width=7).grid(row=1, column=1, sticky="w")
        ttk.Label(sched, text="hold s").grid(row=1, column=2, sticky="e")
        ttk.Entry(sched, textvariable=self.hold_var, width=7).grid(row=1, column=3, sticky="w")
        buttons = [
            ("Add after", self.on_add),
            ("Update", self.on_update),
            ("Remove", self.on_remove),
            ("Jump to", self.on_jump),
            ("Pause", self.live.pause),
            ("Resume", self.live.resume),
            ("Load…", self.on_load),
            ("Save…", self.on_save),
        ]
        for i, (text, cmd) in enumerate(buttons):
            ttk.Button(sched, text=text, command=cmd).grid(row=2 + i // 4, column=i % 4, sticky="ew")
        # tuning
        tune = ttk.LabelFrame(panel, text="Tuning", padding=4)
        tune.pack(fill="x", pady=4)
        self.ctl_var = tk.StringVar(value=self.live.tuning.controller)
        self.aw_var = tk.BooleanVar(value=self.live.tuning.anti_windup)
        self.kc_var, self.ti_var = tk.StringVar(value=""), tk.StringVar(value="")
        ttk.Label(tune, text="controller").grid(row=0, column=0, sticky="w")
        ttk.Combobox(
            tune, values=GUI_CONTROLLERS, textvariable=self.ctl_var, width=11, state="readonly"
        ).grid(row=0, column=1, sticky="w")
        ttk.Checkbutton(tune, text="anti-windup", variable=self.aw_var).grid(row=0, column=2, sticky="w")
        ttk.Label(tune, text=f"kc ({self.labels.kc_unit})").grid(row=1, column=0, sticky="w")
        ttk.Entry(tune, textvariable=self.kc_var, width=8).grid(row=1, column=1, sticky="w")
        ttk.Label(tune, text="ti (s)").grid(row=2, column=0, sticky="w")
        ttk.Entry(tune, textvariable=self.ti_var, width=8).grid(row=2, column=1, sticky="w")
        ttk.Button(tune, text="Apply", command=self.on_apply).grid(row=2, column=2, sticky="ew")

    # -- actions -------------------------------------------------------------------------
    def _guard(self, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except (ThermoCasadiError, ValueError, IndexError) as exc:
            self.status_var.set(f"error: {exc}")
            return None

    def on_start(self) -> None:
        """Start the schedule."""
        self.banner.place_forget()
        run_dir = self._guard(self.live.start)
        if run_dir:
            self.status_var.set(f"running, recording to {run_dir}")

    def on_stop(self) -> None:
        """Stop (heater off at the next sample); the run folder is written in the background."""
        self._guard(self.live.stop, 0.0)
        self.status_var.set("stopping: heater off, writing the run folder")

    def on_emergency(self) -> None:
        """Heater off at the next sample."""
        self.live.emergency_stop()
        self.status_var.set("EMERGENCY STOP: heater off")

    def on_fan(self) -> None:
        """Fan switch: auto (the run's policy), on or off."""
        self.live.set_fan({"auto": None, "on": True, "off": False}[self.fan_var.get()])

    def on_apply(self) -> None:
        """Apply controller, anti-windup and gains (bumplessly while running)."""
        kc = float(self.kc_var.get()) if self.kc_var.get().strip() else None
        ti = float(self.ti_var.get()) if self.ti_var.get().strip() else None
        self._guard(self.live.set_tuning, self.ctl_var.get(), self.aw_var.get(), kc, ti)

    def _rows(self) -> list[tuple[float, float]]:
        return [(s.temperature_c, s.hold_s) for s in self.live.steps()]

    def _selected(self) -> int | None:
        sel = self.tree.selection()
        return int(sel[0]) if sel else None

    def _entry(self) -> tuple[float, float]:
        return float(self.temp_var.get()), float(self.hold_var.get())

    def on_select(self, _event: object = None) -> None:
        """Copy the selected step into the entry fields."""
        self._sync_fields()

    def fields_row(self) -> str | None:
        """The row the °C / hold fields show: the selected one, else the running one, else the first."""
        rows = self.tree.get_children()
        sel = self.tree.selection()
        if sel:
            return sel[0]
        running = [iid for iid in rows if "running" in self.tree.item(iid, "tags")]
        return running[0] if running else (rows[0] if rows else None)

    def _sync_fields(self) -> None:
        """Show :meth:`fields_row`'s step in the fields, when that row changes (typing is not overwritten)."""
        iid = self.fields_row()
        if iid is None or iid == self._fields_iid:
            return
        self._fields_iid = iid
        t, h = self._rows()[int(iid)]
        self.temp_var.set(f"{t:g}")
        self.hold_var.set(f"{h:g}")

    def _edit(self, start: int, rows: list[tuple[float, float]]) -> None:
        self._guard(self.live.edit_steps, rows, start)
        self.refresh_schedule()

    def on_add(self) -> None:
        """Insert a step after the selected one (or at the end)."""
        rows = self._rows()
        i = self._selected()
        at = len(rows) if i is None else i + 1
        entry = self._guard(self._entry)
        if entry:
            self._edit(at, [entry, *rows[at:]])

    def on_update(self) -> None:
        """Change the selected step's temperature and hold."""
        i, entry = self._selected(), self._guard(self._entry)
        if i is not None and entry:
            rows = self._rows()
            self._edit(i, [entry, *rows[i + 1 :]])

    def on_remove(self) -> None:
        """Remove the selected step."""
        i = self._selected()
        if i is not None:
            rows = self._rows()
            self._edit(i, rows[i + 1 :])

    def on_jump(self) -> None:
        """Go to the selected step now."""
        i = self._selected()
        if i is not None:
            self._guard(self.live.jump_to, i)

    def on_load(self) -> None:
        """Load a program YAML."""
        path = filedialog.askopenfilename(filetypes=[("PCR program", "*.yaml *.yml")])
        if path:
            self._guard(self.live.load_program, path)
            self.refresh_schedule()

    def on_save(self) -> None:
        """Save the schedule as a program YAML."""
        path = filedialog.asksaveasfilename(defaultextension=".yaml")
        if path:
            self._guard(self.live.save_program, path)

    def _prefill_gains(self) -> None:
        """Show the gains the PI laws will use (tuned on the model) in the kc / ti fields."""
        gains = self._guard(self.live.gains)
        if gains is not None:
            self.kc_var.set(f"{gains.kc:.4g}")
            self.ti_var.set(f"{gains.ti_s:.4g}")

    def on_close(self) -> None:
        """Closing the window stops the run (heater off), closes the board and the window.

        Pending timers (ours and the canvas's idle redraw) are cancelled first, so
        nothing fires into a destroyed application.
        """
        if self.closed:
            return
        self.closed = True
        for ident in list(self._pending):
            self.root.after_cancel(ident)
        self._pending.clear()
        idle = getattr(self.canvas, "_idle_draw_id", None)  # matplotlib's pending draw_idle
        if idle:
            self.canvas.get_tk_widget().after_cancel(idle)
            self.canvas._idle_draw_id = None
        try:
            self.live.close()
        finally:
            self.root.destroy()

    # -- refresh ---------------------------------------------------------------------------
    def refresh_schedule(self) -> None:
        """Redraw the step table, marking the running step; the selection (and so the fields) is kept."""
        steps = self.live.steps()
        current = self.live.current_step()
        selected = self.tree.selection()
        self.tree.delete(*self.tree.get_children())
        for s in steps:
            hold = "until stop" if s.final_hold else f"{s.hold_s:g}"
            tags = ("running",) if s.index == current else ()
            self.tree.insert(
                "", "end", iid=str(s.index), values=(s.label, f"{s.temperature_c:g}", hold), tags=tags
            )
        kept = [iid for iid in selected if self.tree.exists(iid)]
        if kept:
            self.tree.selection_set(kept)
        elif self._fields_iid is not None and not self.tree.exists(self._fields_iid):
            self._fields_iid = None
        self._sync_fields()

    def poll(self) -> None:
        """Every POLL_MS: plots, values, status, trip banner."""
        try:
            self._update_plot()
            self._update_status()
        finally:
            if not self.closed:
                self.after(POLL_MS, self.poll)

    def _update_plot(self) -> None:
        data = self.live.buffer.window(float(self.window_var.get()))
        t = data["t_s"]
        self.line_sp.set_data(t, data["setpoint_c"])
        self.line_t.set_data(t, data["temperature_c"])
        self.line_v.set_data(t, data["voltage_v"])
        self.line_q.set_data(t, data["q"])
        if t.size:
            span = float(self.window_var.get())
            right = max(t[-1], span)
            self.ax_v.set_xlim(right - span, right)
            for ax in (self.ax_t, self.ax_v, self.ax_q):
                ax.relim()
                ax.autoscale_view(scalex=False)
        self.canvas.draw_idle()

    def _update_status(self) -> None:
        st = self.live.status()
        latest = st["latest"]
        if latest:
            self.values_var.set(now_text(latest, self.labels, st["hold_remaining_s"], st["frozen"]))
        parts = [
            f"board {'connected' if st['connected'] else 'not connected'} ({st['device']})",
            f"state {st['state']}",
            f"controller {st['controller']}",
        ]
        if st["gains"]:
            parts.append(f"kc {st['gains'][0]:.4g} {self.labels.kc_unit}, ti {st['gains'][1]:.4g} s")
        if st.get("late_ms") is not None:
            parts.append(f"late {st['late_ms']:.2f} ms (worst {st['worst_late_ms']:.1f} ms)")
        elif st.get("jitter_p99_ms") is not None:
            parts.append(f"lateness p99 {st['jitter_p99_ms']:.2f} ms")
        if st["overruns"] is not None:
            parts.append(f"overruns {st['overruns']}")
        limit = f"trip above {st['trip_above_c']:g} °C"
        parts.append(f"safety OK ({limit})" if not st["trip"] else f"SAFETY TRIP ({limit})")
        if st["error"]:
            parts.append(st["error"])
        self.status_var.set(" | ".join(parts))
        if st["state"] != self._last_state:
            self.refresh_schedule()
            if st["trip"]:
                self.banner.configure(text=f"SAFETY TRIP — heater off: {st['trip']}")
                self.banner.place(relx=0.0, rely=0.0, relwidth=0.62)
                if self.dialogs:
                    messagebox.showerror("Safety trip", f"The heater was switched off.\n\n{st['trip']}")
        elif st["running"] and self.live.current_step() is not None:
            self._mark_running()
        self._last_state = st["state"]

    def _mark_running(self) -> None:
        current = str(self.live.current_step())
        for iid in self.tree.get_children():
            want = ("running",) if iid == current else ()
            if tuple(self.tree.item(iid, "tags")) != want:
                self.tree.item(iid, tags=want)
        self._sync_fields()  # with nothing selected, the fields follow the highlighted step

    def screenshot(self, path: str | Path) -> Path:
        """Save a PNG of this window as it is on screen (X11).

        Draws the plots and the pending geometry first, but runs no other
        event (``update()`` would, and a due close could destroy the window
        under us).
        """
        from PIL import ImageGrab

        self.canvas.draw()
        self.root.update_idletasks()
        x, y = self.root.winfo_rootx(), self.root.winfo_rooty()
        w, h = self.root.winfo_width(), self.root.winfo_height()
        image = ImageGrab.grab(bbox=(x, y, x + w, y + h), xdisplay=os.environ.get("DISPLAY"))
        buf = io.BytesIO()  # encoded first, then written by the one rule (no link followed)
        image.save(buf, format="PNG")
        return write_atomic(Path(path), buf.getvalue())

    # -- scripted use (tests, documentation figures) ---------------------------------------
    def automate(
        self,
        *,
        autostart: bool = False,
        screenshot: Path | None = None,
        screenshot_after_s: float = 5.0,
        quit_after_s: float | None = None,
    ) -> None:
        """Start, take a screenshot and close the window on timers.

        The delays count from the moment the run has started (``autostart``:
        after the controller is compiled, which may take seconds on a slow
        machine) or else from now, and the window closes only once the
        screenshot is saved, so a late timer can never close it first.
        """

        def timers() -> None:
            if screenshot is not None:
                self._shot_pending = True
                self.after(int(screenshot_after_s * 1000), lambda: self._draw_for_screenshot(screenshot))
            if quit_after_s is not None:
                self.after(int(quit_after_s * 1000), self._request_quit)

        if autostart:
            self.after(300, lambda: (self.on_start(), timers()))
        else:
            timers()

    def _draw_for_screenshot(self, path: Path) -> None:
        self._update_plot()
        self._update_status()
        self.canvas.draw()
        self.root.update_idletasks()
        self.after(150, lambda: self._grab(path))  # let the event loop hand the frame to the X server

    def _grab(self, path: Path) -> None:
        try:
            print(f"screenshot {self.screenshot(path)}", flush=True)
        except Exception as exc:  # reported and turned into exit status 1; the run still stops safely
            self.failure = f"screenshot failed: {type(exc).__name__}: {exc}"
            print(f"thermo-casadi: {self.failure}", file=sys.stderr)
        finally:
            self._shot_pending = False
            if self._quit_requested:
                self.on_close()

    def _request_quit(self) -> None:
        if self._shot_pending:
            self._quit_requested = True  # closes right after the screenshot
        else:
            self.on_close()


def run_app(
    live: LiveRun,
    *,
    autostart: bool = False,
    screenshot: Path | None = None,
    screenshot_after_s: float = 5.0,
    quit_after_s: float | None = None,
    dialogs: bool = True,
) -> int:
    """Open the window and run the Tk main loop until it is closed.

    Parameters
    ----------
    live
        The run manager the window controls.
    autostart
        Start the schedule when the window opens.
    screenshot
        Save a PNG of the window here after ``screenshot_after_s``.
    screenshot_after_s
        Delay of the screenshot in s (from the start of the run with ``autostart``).
    quit_after_s
        Close the window (stopping the run) after this many seconds, counted
        like ``screenshot_after_s``, and never before the screenshot is saved.
    dialogs
        Show a message box on a safety trip.

    Returns
    -------
    int
        0 when the window was closed, 1 if the requested screenshot could not be saved.
    """
    root = tk.Tk()
    app = App(root, live, dialogs=dialogs)
    app.automate(
        autostart=autostart,
        screenshot=screenshot,
        screenshot_after_s=screenshot_after_s,
        quit_after_s=quit_after_s,
    )
    root.mainloop()
    return 1 if app.failure else 0
