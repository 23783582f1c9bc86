"""N link emulators, their simulated hardware and one World, in one process, on one bus.

    loop = asyncio.get_running_loop()              # e.g. bus.clock.run_virtual(main())
    bus = SimBus(bitrate=1_000_000)                # or bus.pcan.PcanBus(interface=..., ...)
    fleet = Fleet(bus, 100, link_length=1.0, target=polygon).start()
    ...                                            # a host on the same bus folds the chain
    fleet.structure()                              # the world's structure as it physically is

Each link is a :class:`Firmware` driven by a :class:`LinkShell`, with a :class:`SimLink`
(actuator, latch, boundary sensor, chain line) in the shared :class:`World`, and its own port
on the bus (so per-node bus faults, reboots and bus-off apply per link). Nothing polls and no
link has a task: an idle link costs nothing; enumeration is one chain-line event per link.

Physical position ``i`` (1-based, from the base) is what the hardware and the world index by;
the node number is what the firmware learned by enumeration (normally the same).

On a segmented network (``network=``, a :class:`bus.segments.Network`) each link's controller is
on its segment's bus, and the links at the layout's gateway positions are gateway modules: the
link with a :class:`bus.gateway_shell.GatewayShell` that forwards between its segment and the
next (docs/segments.md); the link talks through the gateway's upstream controller.
"""
from __future__ import annotations

import asyncio
import functools
from collections import Counter
from collections.abc import Iterable
from typing import Any

from bus.codec import DecodeError
from bus.gateway import GatewayConfig, GatewayCore
from bus.gateway_shell import GatewayShell
from bus.interface import Bus
from bus.protocol import FUNCTION_ID_MASK, Fn, State, make_id, node_of
from bus.secoc import provisioned_key
from link_spec import LinkParams

from ..download import ChunkStreams, ChunkTurns
from ..events import ChunkReceived, SetAcceptanceFilters
from ..filters import link_filters
from ..firmware import Firmware, FirmwareConfig
from ..shell import LinkShell
from .hardware import ChainLineParams, SimChainWiring, SimLink
from .world import World


class Fleet:
    def __init__(self, bus: Bus, n_links: int, *, world: World | None = None,
                 link_length: float = 1.0, p0=(0.0, 0.0), direction_deg: float = 0.0,
                 target: Any = None, params: LinkParams | None = None,
                 chain_line: ChainLineParams | None = None,
                 config: FirmwareConfig | None = None, scheduler: Any = None,
                 prefix: str = "link", shared_chunks: bool = False, network: Any = None,
                 gateway: GatewayConfig | None = None, share_downloads: bool = True):
        self.bus = bus
        #: a segmented network (bus.segments.Network): links on their segments' buses,
        #: gateway modules between them; None: every link on ``bus``
        self.network = network
        self.gateway_config = gateway or GatewayConfig()
        self.gateways: dict[int, GatewayShell] = {}
        self.n = int(n_links)
        self.world = world or World(self.n, link_length, p0, direction_deg, target=target)
        if self.world.n_links < self.n:
            raise ValueError("the world has fewer links than the fleet")
        self.sched = scheduler if scheduler is not None else asyncio.get_running_loop()
        self.wiring = SimChainWiring(self.n, self.sched, chain_line or ChainLineParams())
        # the links hold the provisioned key (bus.secoc; the public demo key in simulation)
        self.config = config or FirmwareConfig(key=provisioned_key())
        self.params = params = params or LinkParams()
        chunk_turns = ChunkTurns()  # every link decodes the same chunks: once for all
        mac_memo: dict = {}         # and verifies the same broadcast AUTH frames
        self._filter_memo: dict = {}  # and node k's filters are one tuple for fleet and link
        self._chunk_turns = chunk_turns
        #: with shared chunks, the links that open the same download share its chunk state
        #: (ChunkStreams): an in-order chunk costs O(1), not O(links); ``_walkers`` are the
        #: shells (by position) that get each chunk one by one, every other one rides a stream.
        #: A segmented network's segments hear each chunk at their own times: one
        #: ChunkStreams (and walkers) per segment, each fed by its segment's chunk port
        groups = [(1, self.n)] if network is None else list(network.layout.segments)
        sharing = shared_chunks and share_downloads
        self._groups = groups
        self._group_streams = [ChunkStreams(self._riding) for _ in groups] if sharing else []
        self.streams = self._group_streams[0] if len(self._group_streams) == 1 else None
        self._walker_groups: list[dict[int, LinkShell]] = [{} for _ in groups]
        self._walkers = self._walker_groups[0]
        self._group_of: list[int] = [0] * (self.n + 1)
        for g, (a, b) in enumerate(groups):
            self._group_of[a:b + 1] = [g] * (b - a + 1)
        self._at: dict[int, int] = {}
        self.shells: list[LinkShell] = []
        for i in range(1, self.n + 1):
            g = self._group_of[i]
            fw = Firmware(self.config, chunk_turns=chunk_turns, mac_memo=mac_memo,
                          chunk_streams=self._group_streams[g] if sharing else None,
                          filter_memo=self._filter_memo)
            # the shell first, then its hardware, notifying the shell's bound method itself
            # (no forwarding closure: a call and ~200 bytes less per link)
            sh = LinkShell(fw, None, self.sched, name=f"{prefix}{i}")
            sh.hw = SimLink(i, self.world, self.sched, self.wiring, sh.on_hw_event, params)
            self.shells.append(sh)
            self._walker_groups[g][i] = sh
            self._at[id(fw)] = i
        self.started = False
        #: PLAN_CHUNK frames reach all links through one shared port (one bus delivery per
        #: chunk instead of N; with ``share_downloads``, one chunk-state update for all the
        #: links of a download too), but per-link bus faults then hit the chunks of all links
        #: together.
        self.shared_chunks = shared_chunks
        self._chunk_ports: list = []

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> Fleet:
        """Attach every link to the bus and power the chain on (cold): the base drives the
        head's chain line, numbers cascade down the chain, the tail reports CHAIN_REPORT."""
        if self.started:
            return self
        self.started = True
        net = self.network
        chunks = (make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK)
        elsewhere = frozenset([chunks])  # one for all links (216 bytes each)
        for i, sh in enumerate(self.shells, start=1):
            bus = self.bus if net is None else self._module_bus(i, sh)
            # pre-program the filters of the number the link will get, so the bus does not
            # re-index 10^4 ports at enumeration (the firmware reprograms them if it differs)
            # node tag: fault specs select links by number (node=5:cut, rx=5)
            sh.attach(bus, filters=self._filters_of(i), node=i)
            if self.shared_chunks:
                sh.filters_elsewhere = elsewhere  # the shared port takes the chunks
        if self.shared_chunks:
            if net is None:
                groups = [(self.bus, self.shells)]
            else:
                lay = net.layout
                groups = [(net.buses[j], self.shells[a - 1:b])
                          for j, (a, b) in enumerate(lay.segments)]
            for j, (bus, shells) in enumerate(groups):
                name = "fleet-chunks" if net is None else f"fleet-chunks{j}"
                self._chunk_ports.append(bus.attach(
                    name, filters=[chunks],
                    callback=functools.partial(self._on_shared_chunk, shells=shells,
                                               group=j)))
        for sh in self.shells:
            sh.power_on()
        return self

    def _filters_of(self, i: int) -> list:
        """The filters link ``i`` will program once numbered (the memo's tuples: the same
        objects the firmware holds), without PLAN_CHUNK when the shared port takes those."""
        full = self._filter_memo.get((i, False))
        if full is None:
            full = self._filter_memo[(i, False)] = link_filters(i)
        if not self.shared_chunks:
            return list(full)
        chunks = (make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK)
        return [f for f in full if f != chunks]

    def _module_bus(self, i: int, sh: LinkShell) -> Any:
        """What link ``i`` attaches to on the network: its segment's bus, or, for a gateway
        module, the port the gateway gives its link."""
        net = self.network
        lay = net.layout
        if not lay.is_gateway(i):
            return net.bus_of(i)
        j = lay.segment_of(i)
        gw = GatewayShell(GatewayCore(self.gateway_config, down_links=lay.links_on(j + 1)),
                          self.sched, name=sh.name)
        gw.attach(net.buses[j], net.buses[j + 1], node=i)
        net.add_gateway(i, gw)
        self.gateways[i] = gw
        sh.on_action = _NodeWatch(sh, gw, sh.on_action)  # the link tells its module its number
        return gw.link_bus

    def _riding(self, dl, riding: bool) -> None:
        """ChunkStreams' listener: a link's download joined or left a shared chunk state."""
        i = self._at.get(id(dl.owner))
        if i is None:
            return
        walkers = self._walker_groups[self._group_of[i]]
        if riding:
            walkers.pop(i, None)
        else:
            walkers[i] = self.shells[i - 1]

    def _on_shared_chunk(self, frame, shells=None, group: int = 0) -> None:
        shells = self.shells if shells is None else shells
        if len(frame.data) != 8 or frame.is_error or frame.is_remote or not frame.is_extended:
            for sh in shells:
                sh.on_frame(frame)  # the generic path counts the bad frame at every link
            return
        ev = ChunkReceived(node_of(frame.arbitration_id), frame.data)  # one for all links
        streams = self._group_streams[group] if self._group_streams else None
        if streams is not None:
            try:
                turns = self._chunk_turns.turns(frame.data)
            except DecodeError:
                turns = None
            # a chunk that opens a download (its PLAN_BEGIN was lost) opens it for every link
            # that would, before the chunk: those downloads start together and share a state
            sess = frame.data[0] & 0xF
            for sh in list(self._walkers.values()):
                if not sh.offline:
                    sh.fw.open_download_for(sess)
            for c in streams.streams():
                # what every rider would do with it alone, once; anything else: each alone
                if turns is None or not streams.deliver(c, ev.chunk, sess, turns):
                    for dl in list(c.riders):
                        dl.unshare()
            walkers = self._walker_groups[group]
            order = shells if len(walkers) == len(shells) else \
                [walkers[i] for i in sorted(walkers)]
            for sh in order:
                # a link that holds this plan only counts it: without an event and a call
                if sh.offline or sh.busy or not sh.fw.count_dup_chunk(sess):
                    sh.on_chunk(ev)
            return
        for sh in shells:
            sh.on_chunk(ev)

    def close(self) -> None:
        for sh in self.shells:
            if sh.port is not None:
                try:
                    sh.port.close()
                except Exception:  # pragma: no cover
                    pass

    # -- access -----------------------------------------------------------------------------
    def shell(self, position: int) -> LinkShell:
        return self.shells[position - 1]

    def firmware(self, position: int) -> Firmware:
        return self.shells[position - 1].fw

    def hardware(self, position: int) -> SimLink:
        return self.shells[position - 1].hw

    def __len__(self) -> int:
        return self.n

    def __iter__(self) -> Iterable[LinkShell]:
        return iter(self.shells)

    # -- fault injection --------------------------------------------------------------------
    def reboot(self, position: int, reason: int = 2, down_s: float | None = None) -> None:
        """Reboot one link (watchdog by default): it drops off the bus, its actuator brakes,
        then it boots with what its hardware reads and sends BOOTUP."""
        self.shells[position - 1].reboot(reason, down_s)

    def cut_off(self, position: int, duration: float | None = None, flush: bool = True) -> None:
        """Take one link off the bus (a broken transceiver / bus-off) for ``duration`` seconds
        (None: until :meth:`reconnect`); a gateway module: both its controllers. Needs a bus
        with ``set_online`` (SimBus)."""
        for bus, port in self._controllers(position):
            self._set_online(bus, port, False, flush=flush)
        if duration is not None:
            self.sched.call_at(self.sched.time() + duration, self.reconnect, position)

    def reconnect(self, position: int) -> None:
        for bus, port in self._controllers(position):
            self._set_online(bus, port, True)

    def _controllers(self, position: int) -> list[tuple[Any, Any]]:
        gw = self.gateways.get(position)
        if gw is not None:
            return list(zip(gw.buses, gw.ports, strict=True))
        bus = self.bus if self.network is None else self.network.bus_of(position)
        return [(bus, self.shells[position - 1].port)]

    @staticmethod
    def _set_online(bus: Any, port: Any, online: bool, flush: bool = False) -> None:
        set_online = getattr(bus, "set_online", None)  # a simulated bus's control
        if set_online is None:
            raise TypeError(f"{type(bus).__name__} cannot take a link off the bus "
                            "(needs a simulated bus)")
        set_online(port, online, flush=flush)

    def power_off(self, position: int) -> None:
        """The module at ``position`` loses power for good: its link brakes and goes silent,
        its chain line drops; a gateway module also stops forwarding (the chain is split
        there)."""
        self.shells[position - 1].power_off()
        gw = self.gateways.get(position)
        if gw is not None:
            gw.power_off()

    def jam(self, position: int, jammed: bool = True) -> None:
        self.hardware(position).actuator.jam(jammed)

    def fail_latch(self, position: int, failed: bool = True) -> None:
        self.hardware(position).latch.fail = failed

    def lie_boundary(self, position: int, value: bool | None) -> None:
        self.hardware(position).boundary.lie = value

    # -- reports ----------------------------------------------------------------------------
    def structure(self):
        """The world's structure (joint positions p0..p(laid) in chain order, latch contacts,
        world faults such as collisions)."""
        return self.world.structure()

    def states(self) -> Counter:
        return Counter(sh.fw.state.name for sh in self.shells)

    def counters(self) -> Counter:
        c: Counter = Counter()
        for sh in self.shells:
            c.update(sh.fw.counters)
        for streams in self._group_streams:
            c.update(streams.pending_counts())
        return c

    def folded(self) -> int:
        return sum(1 for sh in self.shells if sh.fw.state == State.folded)

    def faults(self) -> list[tuple[int, str]]:
        return [(i, sh.fw.fault_code.name) for i, sh in enumerate(self.shells, start=1)
                if sh.fw.state == State.fault]

    def auth_summary(self) -> dict:
        """What the links made of the host frames' AUTH frames (bus.secoc): ``verified`` (acted
        on), ``refused`` (replayed, an earlier epoch, a plan its digest contradicts) and
        ``waiting`` (frames or AUTH frames without a partner: forged, or lost halves)."""
        c = self.counters()
        return {"verified": c["authenticated"] + c["epochs_opened"] + c["epoch_repeats"],
                "refused": c["auth_replayed"] + c["auth_stale_epoch"] + c["auth_bad_mac"] +
                c["plan_digest_mismatch"],
                "waiting": sum(sh.fw.auth.unmatched() for sh in self.shells
                               if sh.fw.auth is not None)}

    def gateway_summary(self) -> list[dict]:
        return [gw.summary() for _, gw in sorted(self.gateways.items())]

    def summary(self) -> dict:
        return {"links": self.n, "laid": self.world.laid, "states": dict(self.states()),
                "world_faults": [f.to_json() for f in self.world.faults],
                "link_faults": self.faults(),
                "frames_sent": sum(sh.sent for sh in self.shells),
                "counters": dict(self.counters())}


class _NodeWatch:
    """A gateway module's link tells the gateway its node number (the action hook of its
    shell: the firmware programs new acceptance filters whenever its number changes)."""

    __slots__ = ("gw", "prev", "sh")

    def __init__(self, sh: LinkShell, gw: GatewayShell, prev: Any = None):
        self.sh, self.gw, self.prev = sh, gw, prev

    def __call__(self, action: Any) -> None:
        if type(action) is SetAcceptanceFilters:
            self.gw.node_assigned(self.sh.fw.node)
        if self.prev is not None:
            self.prev(action)
