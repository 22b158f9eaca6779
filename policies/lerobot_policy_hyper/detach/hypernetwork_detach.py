"""DeTaCH's hypernetwork: Weight Initialisation Network + T learned refinement steps (paper §3.2, A.4, A.9).

Parameters of every target layer are tokenised row-wise (one token per output neuron, from [W_i[j] | b_i[j]]);
activations are tokenised per neuron. One refinement step simulates a forward pass (parameter tokens query the
previous layer's activations), a backward pass (Jacobian estimates and a chain rule, all cross-attention),
turns the pseudo-gradient tokens into row updates with a meta-network MLP, and adds them to the weights
(Algorithm 1).
"""

import math

import torch
from torch import Tensor, nn

from lerobot_hyper.attention import CrossAttentionBlock, padding_mask, sinusoidal_positions
from lerobot_hyper.target_mlp import GeneratedWeights, MLPShape, kaiming_rows
from lerobot_hyper.text_encoders import EncodedText

from .configuration_detach import DetachConfig


def _mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, out_dim))


def _row_queries(shape: MLPShape, dim: int) -> nn.ParameterList:
    """One learnable query per output row of every layer, drawn i.i.d. N(0, 1): near-orthogonal from the
    start.

    Position codes that neighbouring rows share most dimensions of would make every row token (and so every
    generated row) nearly the same vector, i.e. rank-1 weight matrices that train poorly.
    """
    return nn.ParameterList(
        nn.Parameter(torch.randn(shape.layer(i)[1], dim)) for i in range(shape.num_layers)
    )


class RowHead(nn.Module):
    """Token (dim) -> one generated row [W_row | b_row], as `multiplier * Linear(token)` with multiplier 1 /
    dim.

    Adam moves every weight of a linear head by about the learning rate per step, whatever its gradient's
    size, so a plain head would change each generated weight by about lr * dim * |token| per step: relative to
    the small weights of an MLP (~ sqrt(2 / fan_in)), tens of times faster than a weight trained directly,
    which wrecks the generated MLP within a few steps at ordinary learning rates. The 1 / dim output
    multiplier (its initialisation scaled up to match) brings a generated weight's step back to about the
    learning rate.

    `init_std`: the generated weights' standard deviation at initialisation for unit-variance tokens
    (hyperfan-in: sqrt(gain / fan_in)); None initialises the head to zero (a refinement step that starts as
    the identity).
    """

    def __init__(self, dim: int, fan_in: int, init_std: float | None):
        super().__init__()
        self.multiplier = 1.0 / dim
        self.linear = nn.Linear(dim, fan_in + 1)
        nn.init.zeros_(self.linear.bias)
        if init_std is None:
            nn.init.zeros_(self.linear.weight)
        else:
            nn.init.normal_(self.linear.weight[:-1], std=init_std / (self.multiplier * math.sqrt(dim)))
            nn.init.zeros_(self.linear.weight[-1])  # biases start at zero

    def forward(self, tokens: Tensor) -> Tensor:
        return self.multiplier * self.linear(tokens)


class WeightInitNetwork(nn.Module):
    """theta^0 = WIN(e_l): a transformer over row query tokens with cross-attention to the instruction
    tokens."""

    def __init__(self, config: DetachConfig, shape: MLPShape, text_dim: int):
        super().__init__()
        self.shape = shape
        dim = config.token_dim
        self.text_proj = nn.Linear(text_dim, dim)
        self.row_queries = _row_queries(shape, dim)
        layer = nn.TransformerDecoderLayer(
            dim,
            config.num_heads,
            dim_feedforward=config.ffn_mult * dim,
            dropout=0.0,
            batch_first=True,
            norm_first=True,
        )
        self.decoder = nn.TransformerDecoder(layer, config.win_num_layers, norm=nn.LayerNorm(dim))
        self.row_heads = nn.ModuleList()
        for i in range(shape.num_layers):
            fan_in, _ = shape.layer(i)
            gain = 2.0 if i < shape.num_layers - 1 else 1.0  # ReLU layers, then the linear output layer
            self.row_heads.append(RowHead(dim, fan_in, init_std=math.sqrt(gain / fan_in)))

    def forward(self, text: EncodedText) -> GeneratedWeights:
        count = text.tokens.shape[0]
        memory = self.text_proj(text.tokens)
        queries = torch.cat(list(self.row_queries), dim=0).unsqueeze(0).expand(count, -1, -1)
        rows = self.decoder(queries, memory, memory_key_padding_mask=padding_mask(text.mask))
        sizes = [self.shape.layer(i)[1] for i in range(self.shape.num_layers)]
        return [head(part) for head, part in zip(self.row_heads, rows.split(sizes, dim=1), strict=True)]


class SharedInitialWeights(nn.Module):
    """Learned task-independent theta^0 (the "w/o WIN" ablation, HyPoGen's initialisation)."""

    def __init__(self, shape: MLPShape):
        super().__init__()
        self.rows = nn.ParameterList([nn.Parameter(r) for r in kaiming_rows(shape)])

    def forward(self, text: EncodedText) -> GeneratedWeights:
        count = text.tokens.shape[0]
        return [r.expand(count, -1, -1) for r in self.rows]


class RefinementStep(nn.Module):
    """One simulated optimisation step: forward simulator, backward simulator and meta-network (Eqs. 11-13).

    tau_0, the activation tokens the forward simulation starts from (Algorithm 1, line 6), is by default
    CrossAttn(e_l, omega_1, learnable): the instruction tokens query the first layer's row tokens and read
    learned per-row values, so tau_0 depends on the task and on the current weights (one token per instruction
    token).
    `input_activation="input_neurons"` instead lets one learned query per input neuron attend to the
    instruction.
    """

    def __init__(self, config: DetachConfig, shape: MLPShape):
        super().__init__()
        self.shape = shape
        self.input_activation_mode = config.input_activation
        dim = config.token_dim

        def block(separate_values: bool = False) -> CrossAttentionBlock:
            return CrossAttentionBlock(
                dim, config.num_heads, config.ffn_mult, separate_values=separate_values
            )

        if self.input_activation_mode == "algorithm1":
            self.input_activation = block(separate_values=True)  # tau_0 = CrossAttn(e_l, omega_1, learnable)
            self.first_layer_values = nn.Parameter(torch.randn(shape.layer(0)[1], dim))
        else:
            self.input_activation = block()  # tau_0 = CrossAttn(input-neuron tokens, e_l)
            self.input_neurons = nn.Parameter(torch.randn(shape.dims[0], dim))
        self.forward_sim = block()  # tau_i = CrossAttn(omega_i, tau_{i-1})
        self.output_gradient = block()  # dL/dz_n = CrossAttn(tau_n, e_l): the task defines the loss
        self.jacobian_activation = block()  # dz_i/dz_{i-1} = CrossAttn(omega_i, tau_{i-1})
        self.jacobian_parameter = block()  # dz_i/dtheta_i = CrossAttn(tau_{i-1}, omega_i)
        self.chain_rule = block()  # dL/dz_{i-1} from dL/dz_i and dz_i/dz_{i-1}
        self.parameter_gradient = block()  # grad omega_i = CrossAttn(dL/dz_i, dz_i/dtheta_i)
        self.layer_codes = nn.Parameter(sinusoidal_positions(shape.num_layers, dim))
        # Meta-network: pseudo-gradient row tokens -> row updates (normalised tokens, an MLP, a RowHead whose
        # zero initialisation makes a fresh step the identity).
        self.update_heads = nn.ModuleList(
            nn.Sequential(
                nn.LayerNorm(dim), nn.Linear(dim, dim), nn.GELU(), RowHead(dim, shape.layer(i)[0], None)
            )
            for i in range(shape.num_layers)
        )

    def _initial_activation(
        self, omega_first: Tensor, text_tokens: Tensor, text_padding: Tensor
    ) -> tuple[Tensor, Tensor | None]:
        """tau_0 and its padding mask (True at padded tokens) for the attention blocks that read it."""
        if self.input_activation_mode == "algorithm1":
            values = self.first_layer_values.unsqueeze(0).expand(omega_first.shape[0], -1, -1)
            return self.input_activation(text_tokens, omega_first, values=values), text_padding
        queries = self.input_neurons.unsqueeze(0).expand(text_tokens.shape[0], -1, -1)
        return self.input_activation(queries, text_tokens, text_padding), None

    def forward(
        self, weights: GeneratedWeights, row_tokens: list[Tensor], text_tokens: Tensor, text_padding: Tensor
    ) -> GeneratedWeights:
        n = self.shape.num_layers
        omega = [tokens + self.layer_codes[i] for i, tokens in enumerate(row_tokens)]
        # Forward simulation: activations of every layer, as neuron tokens.
        tau0, tau0_padding = self._initial_activation(omega[0], text_tokens, text_padding)
        tau = [tau0]
        padding = [tau0_padding] + [
            None
        ] * n  # tau_i for i > 0 has one token per row of layer i: never padded
        for i in range(n):
            tau.append(self.forward_sim(omega[i], tau[i], padding[i]))
        # Backward simulation, output to input.
        upstream = self.output_gradient(tau[n], text_tokens, text_padding)
        updates: list[Tensor] = [None] * n  # type: ignore[list-item]
        for i in reversed(range(n)):
            jac_param = self.jacobian_parameter(tau[i], omega[i])
            grad_rows = self.parameter_gradient(upstream, jac_param, padding[i])
            updates[i] = self.update_heads[i](grad_rows)
            if i > 0:
                # Shapes force the queries to index layer i's inputs; the upstream gradient rides in the keys.
                jac_act = self.jacobian_activation(omega[i], tau[i])
                upstream = self.chain_rule(tau[i], jac_act + upstream)
        return [w + u for w, u in zip(weights, updates, strict=True)]


class DetachHypernetwork(nn.Module):
    """H_phi: instruction features -> all target weights, theta^T = refine^T(WIN(e_l))."""

    def __init__(self, config: DetachConfig, shape: MLPShape, text_dim: int):
        super().__init__()
        self.shape = shape
        self.initial = (
            WeightInitNetwork(config, shape, text_dim) if config.use_win else SharedInitialWeights(shape)
        )
        self.steps = nn.ModuleList(RefinementStep(config, shape) for _ in range(config.num_refinement_steps))
        if config.num_refinement_steps:
            self.text_proj = nn.Linear(text_dim, config.token_dim)
            # Row tokeniser (MLP encoder per layer), shared by all steps: the parameter space is the same.
            self.row_encoders = nn.ModuleList(
                _mlp(shape.layer(i)[0] + 1, config.token_dim, config.token_dim)
                for i in range(shape.num_layers)
            )

    def forward(self, text: EncodedText) -> GeneratedWeights:
        weights = self.initial(text)
        if not self.steps:
            return weights
        text_tokens = self.text_proj(text.tokens)
        text_padding = padding_mask(text.mask)
        for step in self.steps:
            row_tokens = [encoder(rows) for encoder, rows in zip(self.row_encoders, weights, strict=True)]
            weights = step(weights, row_tokens, text_tokens, text_padding)
        return weights


class HyperZeroGenerator(nn.Module):
    """Direct MLP generator (HyperZero): pooled instruction embedding -> MLP -> one linear head per layer."""

    def __init__(self, config: DetachConfig, shape: MLPShape, text_dim: int):
        super().__init__()
        self.shape = shape
        hidden_dim, num_layers = config.hyperzero_hidden_dim, config.hyperzero_num_layers
        layers: list[nn.Module] = []
        width = text_dim
        for _ in range(num_layers):
            layers += [nn.Linear(width, hidden_dim), nn.ReLU()]
            width = hidden_dim
        self.body = nn.Sequential(*layers, nn.LayerNorm(hidden_dim))
        self.heads = nn.ModuleList()
        for i in range(shape.num_layers):
            fan_in, fan_out = shape.layer(i)
            head = nn.Linear(hidden_dim, fan_out * (fan_in + 1))
            std = math.sqrt((2.0 if i < shape.num_layers - 1 else 1.0) / (hidden_dim * fan_in))
            nn.init.normal_(head.weight, std=std)
            nn.init.zeros_(head.bias)
            self.heads.append(head)

    def forward(self, text: EncodedText) -> GeneratedWeights:
        z = self.body(text.pooled())
        rows = []
        for i, head in enumerate(self.heads):
            fan_in, fan_out = self.shape.layer(i)
            rows.append(head(z).view(-1, fan_out, fan_in + 1))
        return rows


class MonolithicWeights(nn.Module):
    """The monolithic baseline: one set of target-MLP weights for every instruction (nothing is generated).

    The instruction enters the MLP as an input instead (the policy concatenates the pooled frozen text
    embedding to the observation features), so language and observations are fused in shared weights: the
    task-state entangled design DeTaCH is compared against, at the same width and depth.
    """

    def __init__(self, shape: MLPShape):
        super().__init__()
        self.rows = nn.ParameterList([nn.Parameter(r) for r in kaiming_rows(shape)])

    def forward(self, text: EncodedText) -> GeneratedWeights:
        return list(self.rows)
