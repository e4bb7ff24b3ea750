/* FMI 2.0 Co-Simulation and Model Exchange wrapper around the cm_model interface.
 *
 * With CM_MODEL_EXCHANGE (fmu.toml's interfaces), the Model Exchange entry points too:
 * the importer integrates inst->x, and events go through cm_event_update.
 *
 * Real, Integer and Boolean variables, each held as a double and indexed by
 * value reference (cm_vr_types gives its type); String variables as text in
 * inst->s. FMU state
 * serialization is not offered (canGetAndSetFMUstate="false").
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "cm_model.h"

static void fmi2_forward_log(cm_instance *inst, cm_status status,
                             const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)inst->callbacks;
    if (cb && cb->logger) {
        cb->logger(cb->componentEnvironment, inst->name, (fmi2Status)status,
                   category, "%s", message);
    }
}

#define INST ((cm_instance *)c)
#define CHECK_INSTANCE(c) if (!(c)) return fmi2Error

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                              fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    cm_instance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    inst = (cm_instance *)calloc(1, sizeof(cm_instance));
    if (!inst) return NULL;
    strncpy(inst->name, instanceName ? instanceName : "instance", sizeof inst->name - 1);
    inst->callbacks = functions;
    inst->env = functions->componentEnvironment;
    inst->log = fmi2_forward_log;
    inst->logging_on = loggingOn;
    if ((fmuType == fmi2CoSimulation && !CM_CO_SIMULATION) || (fmuType == fmi2ModelExchange && !CM_MODEL_EXCHANGE)) {
        cm_log(inst, CM_ERROR, "logStatusError", "this FMU does not offer %s",
               fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        free(inst);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, CM_GUID) != 0) {
        cm_log(inst, CM_ERROR, "logStatusError", "GUID mismatch: expected %s, got %s",
               CM_GUID, fmuGUID ? fmuGUID : "(null)");
        free(inst);
        return NULL;
    }
    cm_set_defaults(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                               size_t nCategories, const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    CHECK_INSTANCE(c);
    INST->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK_INSTANCE(c);
    INST->time = startTime;
    INST->r[VR_time] = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    return (fmi2Status)cm_finish_initialization(INST);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE(c);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE(c);
    cm_set_defaults(INST);
    return fmi2OK;
}

/* Whether every value reference is a known, addressable variable of `type`; else logs it. */
static int references_ok(cm_instance *inst, const char *call, const fmi2ValueReference vr[], size_t nvr,
                         cm_type type) {
    size_t bad = 0;
    if (cm_count_values(vr, nvr, type, &bad) >= 0) return 1;
    cm_log(inst, CM_ERROR, "logStatusError", "%s: %u is not the value reference of a variable of its type",
           call, vr[bad]);
    return 0;
}

/* Real, Integer and Boolean variables: each held as a double, each value reference checked for its type. */
#define TYPED_ACCESSORS(NAME, CTYPE, CODE, FROM_DOUBLE)                                          \
    fmi2Status fmi2Get##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,       \
                             CTYPE value[]) {                                                  \
        size_t i;                                                                              \
        cm_status status;                                                                      \
        CHECK_INSTANCE(c);                                                                     \
        if (!references_ok(INST, "fmi2Get" #NAME, vr, nvr, CODE)) return fmi2Error;            \
        status = cm_refresh_outputs(INST);                                                     \
        if (status > CM_WARNING) return (fmi2Status)status;                                    \
        for (i = 0; i < nvr; i++) value[i] = FROM_DOUBLE(INST->r[vr[i]]);                      \
        return (fmi2Status)status;                                                             \
    }                                                                                          \
    fmi2Status fmi2Set##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,       \
                             const CTYPE value[]) {                                            \
        size_t i;                                                                              \
        CHECK_INSTANCE(c);                                                                     \
        if (!references_ok(INST, "fmi2Set" #NAME, vr, nvr, CODE)) return fmi2Error;            \
        for (i = 0; i < nvr; i++) INST->r[vr[i]] = (double)value[i];                           \
        INST->inputs_changed = 1;                                                              \
        return fmi2OK;                                                                         \
    }

#define AS_REAL(x) (x)
#define AS_INTEGER(x) ((fmi2Integer)(x))
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi2True : fmi2False)
TYPED_ACCESSORS(Real, fmi2Real, CM_FLOAT64, AS_REAL)
TYPED_ACCESSORS(Integer, fmi2Integer, CM_INT32, AS_INTEGER)
TYPED_ACCESSORS(Boolean, fmi2Boolean, CM_BOOLEAN, AS_BOOLEAN)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    size_t i;
    cm_status status;
    CHECK_INSTANCE(c);
    if (!references_ok(INST, "fmi2GetString", vr, nvr, CM_STRING)) return fmi2Error;
    status = cm_refresh_outputs(INST);
    if (status > CM_WARNING) return (fmi2Status)status;
    for (i = 0; i < nvr; i++) value[i] = INST->s[cm_vr_slots[vr[i]]];  /* valid until the next call */
    return (fmi2Status)status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t i;
    CHECK_INSTANCE(c);
    if (!references_ok(INST, "fmi2SetString", vr, nvr, CM_STRING)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (cm_set_text(INST, vr[i], value[i]) != CM_OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    cm_status status;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    CHECK_INSTANCE(c);
    if (!INST->initialized) {
        cm_log(INST, CM_ERROR, "logStatusError", "fmi2DoStep called before initialization");
        return fmi2Error;
    }
    status = cm_step(INST, currentCommunicationPoint, communicationStepSize);
    /* FMI 2.0 section 4.2.2: a step that ends the simulation returns fmi2Discard, and
     * fmi2GetBooleanStatus(fmi2Terminated) then says so. */
    if (INST->terminate_requested && status <= CM_WARNING) {
        return fmi2Discard;
    }
    return (fmi2Status)status;
}

/* Not offered (the model description says so); each call is an error. */
#define NOT_OFFERED(call)                                                             \
    cm_log(INST, CM_ERROR, "logStatusError", call " is not supported by this FMU"); \
    return fmi2Error

fmi2Status fmi2CancelStep(fmi2Component c) { CHECK_INSTANCE(c); NOT_OFFERED("fmi2CancelStep"); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s; CHECK_INSTANCE(c); NOT_OFFERED("fmi2GetFMUstate");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    (void)s; CHECK_INSTANCE(c); NOT_OFFERED("fmi2SetFMUstate");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s; CHECK_INSTANCE(c); NOT_OFFERED("fmi2FreeFMUstate");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; CHECK_INSTANCE(c); NOT_OFFERED("fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; CHECK_INSTANCE(c); NOT_OFFERED("fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) {
    (void)b; (void)n; (void)s; CHECK_INSTANCE(c); NOT_OFFERED("fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    CHECK_INSTANCE(c); NOT_OFFERED("fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK_INSTANCE(c); NOT_OFFERED("fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK_INSTANCE(c); NOT_OFFERED("fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value; CHECK_INSTANCE(c); NOT_OFFERED("fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE(c);
    if (s != fmi2LastSuccessfulTime || !value) { NOT_OFFERED("fmi2GetRealStatus of this kind"); }
    *value = INST->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value; CHECK_INSTANCE(c); NOT_OFFERED("fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE(c);
    if (s != fmi2Terminated || !value) { NOT_OFFERED("fmi2GetBooleanStatus of this kind"); }
    *value = INST->terminate_requested ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value; CHECK_INSTANCE(c); NOT_OFFERED("fmi2GetStringStatus");
}

#if CM_MODEL_EXCHANGE
/* Model Exchange: the importer's solver owns the continuous states between events. */

/* Whether the importer's count nx is the model's; else logs it. */
static int count_ok(cm_instance *inst, const char *call, size_t n, size_t expected) {
    if (n == expected) return 1;
    cm_log(inst, CM_ERROR, "logStatusError", "%s: n is %zu, the model has %zu", call, n, expected);
    return 0;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    cm_event_info event;
    cm_status status;
    CHECK_INSTANCE(c);
    status = cm_event_update(INST, &event);
    info->newDiscreteStatesNeeded = fmi2False;  /* one update reaches the fixed point */
    info->terminateSimulation = INST->terminate_requested ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = event.values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = event.next_time_defined ? fmi2True : fmi2False;
    info->nextEventTime = event.next_time;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_INSTANCE(c);
    *enterEventMode = fmi2False;
    *terminateSimulation = INST->terminate_requested ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK_INSTANCE(c);
    cm_set_time(INST, time);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK_INSTANCE(c);
    if (!count_ok(INST, "fmi2SetContinuousStates", nx, CM_NUM_STATES)) return fmi2Error;
    cm_set_states(INST, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    CHECK_INSTANCE(c);
    if (!count_ok(INST, "fmi2GetDerivatives", nx, CM_NUM_STATES)) return fmi2Error;
    cm_get_derivatives(INST, derivatives);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    CHECK_INSTANCE(c);
    if (!count_ok(INST, "fmi2GetEventIndicators", ni, CM_NUM_EVENT_INDICATORS)) return fmi2Error;
    cm_get_event_indicators(INST, eventIndicators);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK_INSTANCE(c);
    if (!count_ok(INST, "fmi2GetContinuousStates", nx, CM_NUM_STATES)) return fmi2Error;
    memcpy(x, INST->x, sizeof(double) * nx);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    CHECK_INSTANCE(c);
    if (!count_ok(INST, "fmi2GetNominalsOfContinuousStates", nx, CM_NUM_STATES)) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
#endif
